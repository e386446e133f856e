#include "ff/core/rigid3.h"

namespace ff {
template class Rigid3<double>;
template class Rigid3<float>;
}  // namespace ff
