// Trajectory geometry: an episode's state path (its first three state dimensions, the
// end-effector position in OXE datasets, or two for planar tasks such as PushT, z-scored with the dataset's own
// statistics) as a point cloud. A fixed-length resampling is the vector the index searches; the symmetric Chamfer
// distance (exact, all point pairs) rescores candidates, so "same motion, other words" is found.
#pragma once

#include <vector>

#include "store/store.h"

namespace vlaf::index {

inline constexpr int kTrajectoryPoints = 16;

// The z-scored xyz path of episode `e` (length x 3; z = 0 for a dataset with two state dims).
// Empty when the dataset has fewer than two state dims.
std::vector<float> EpisodePath(const store::Store& store, uint64_t e);

// The path resampled at kTrajectoryPoints evenly spaced arc lengths (kTrajectoryPoints x 3).
std::vector<float> ResamplePath(const std::vector<float>& path);

// Symmetric Chamfer distance: the mean nearest-neighbour distance from a to b plus from b to a.
// Requires both non-empty (n x 3 row-major).
double ChamferDistance(const std::vector<float>& a, const std::vector<float>& b);

}  // namespace vlaf::index
