// Static particles from the KinectFusion TSDF (thesis 5.2.4, Figure 5.13 left): every surface
// voxel, i.e. every observed voxel next to the zero level set of the TSDF ("TSDF values within
// a threshold close to zero"), becomes one static sphere the dynamic particles collide with.
//
// The thesis makes them during the integration sweep. Here the extraction is its own pass, but
// it only visits the occupied 8^3 bricks of the volume (the occupancy grid the integration
// keeps), in parallel, so it costs a fraction of an integration; UpdateStaticParticles redoes
// only the bricks a caller names (e.g. those the last frame touched).
// Units: metres, world frame (the volume's frame).
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "ff/fusion/tsdf_volume.h"

namespace ff::particles {

struct StaticExtractOptions {
  // A surface voxel sits next to a zero crossing of the TSDF along x, y or z and is the nearer
  // of the pair to it (so it lies within half a voxel of the surface: a shell one voxel thick,
  // one particle per surface voxel as in Figure 5.13). Crossings where the stored |tsdf *
  // truncation| exceeds this many voxel edges are ignored: those are the +mu / -mu jumps at
  // silhouettes and unobserved space, not surfaces. (The projective TSDF reads up to ~1.4 times
  // the true distance on oblique surfaces, hence more than the 0.5 a plane needs.)
  float max_distance_voxels = 1.5f;
  // Voxels fused fewer times than this are not trusted (1 = anything ever observed).
  int min_weight = 1;
  // Also compute unit normals from the TSDF gradient (Figure 5.13 middle); costs 6 trilinear
  // samples per particle, and the physics does not need them.
  bool normals = false;
  void Check() const;
};

/// Surface points of a volume. `blocks[n]` is the brick (TsdfVolume::BlockIndex) point n came
/// from, so an update can replace the points of chosen bricks.
struct StaticParticles {
  std::vector<Eigen::Vector3f> positions;  // voxel centres, world frame
  std::vector<Eigen::Vector3f> normals;    // unit; empty unless options.normals; zero where undefined
  std::vector<uint32_t> blocks;
  std::size_t size() const { return positions.size(); }
};

/// All surface voxels of the occupied bricks of `volume`, in brick order. `truncation_m` must
/// be the integration truncation (the TSDF is stored divided by it). Reuses `out`'s capacity.
void ExtractStaticParticles(const fusion::TsdfVolume& volume, float truncation_m,
                            const StaticExtractOptions& options, StaticParticles& out);

/// Incremental form: drops the points of the listed bricks from `particles` and appends the
/// bricks' current surface voxels (an unoccupied brick just loses its points). Brick indices
/// must be < the volume's number of bricks.
void UpdateStaticParticles(const fusion::TsdfVolume& volume, float truncation_m,
                           const StaticExtractOptions& options,
                           const std::vector<uint32_t>& block_indices, StaticParticles& particles);

}  // namespace ff::particles
