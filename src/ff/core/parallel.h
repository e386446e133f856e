// ParallelFor: the one loop primitive every CPU kernel uses (OpenMP underneath).
//
// Kernels are written as a per-row (or per-item) body; ParallelFor splits the range statically
// across the machine's cores. A body must not throw.
#pragma once

#include <omp.h>

namespace ff {

/// Calls body(i) for i in [begin, end) on all cores.
template <typename Body>
void ParallelFor(int begin, int end, Body&& body) {
#pragma omp parallel for schedule(static)
  for (int i = begin; i < end; ++i) body(i);
}

/// Like ParallelFor with dynamic scheduling in chunks, for uneven work per item.
template <typename Body>
void ParallelForDynamic(int begin, int end, int chunk, Body&& body) {
#pragma omp parallel for schedule(dynamic, chunk)
  for (int i = begin; i < end; ++i) body(i);
}

/// Number of worker threads ParallelFor uses.
inline int NumThreads() { return omp_get_max_threads(); }

/// Per-thread index inside a parallel region (0 outside).
inline int ThreadIndex() { return omp_get_thread_num(); }

}  // namespace ff
