// Contour inpainting (thesis 3.6): dense depth inside a silhouette from the depths along its
// contour. The depth inside solves the Laplace equation (every inside pixel is the mean of its
// four neighbours) with the contour depths as boundary values: the smoothest surface spanning
// the silhouette, exact for a plane. A pull-push pass (a pyramid of boundary means, pulled to
// the coarsest level and pushed back) gives the initial guess; successive over-relaxation
// (Gauss-Seidel with factor `sor`) then converges in few sweeps.
//
// Pixels of the rectified left view; depth in metres, 0 outside the silhouette.
#pragma once

#include "ff/core/image.h"
#include "ff/retrodepth/pipeline.h"

namespace ff::retrodepth {

struct InpaintOptions {
  int max_iterations = 2000;  // SOR sweeps at most
  float tolerance_m = 1e-6f;  // stop when no pixel changes by more than this in a sweep
  float sor = 1.9f;           // over-relaxation factor in (0, 2): 1 = plain Gauss-Seidel
  bool pull_push = true;      // initialise by pull-push (else by the mean boundary depth)
  void Check() const;
};

/// Fills `depth` (resized to width x height, 0 outside) inside the region enclosed by the
/// contour's pixels (holes are filled too), with the contour's depths fixed on its pixels.
/// Returns the number of sweeps run; throws ff::Error when the contour has no valid depth.
int InpaintSilhouette(const Contour3D& silhouette, int width, int height,
                      const InpaintOptions& options, Image<float>& depth);

}  // namespace ff::retrodepth
