#include "commands.h"
#include "ff/sim/sim_source.h"

namespace ff::cli {

void RegisterAllSources() { ff::sim::RegisterSimSource(); }

}  // namespace ff::cli
