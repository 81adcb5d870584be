#include "index/trajectory_embedding.h"

#include <Eigen/Core>

#include <algorithm>
#include <cmath>

#include "util/error.h"

namespace vlaf::index {

std::vector<float> EpisodePath(const store::Store& store, uint64_t e) {
  const store::EpisodeRecord& rec = store.episode(e);
  const store::DatasetInfo& ds = store.manifest().datasets[rec.dataset];
  const int dims = static_cast<int>(std::min<size_t>(3, ds.spec.state_names.size()));
  if (dims < 2) return {};
  std::vector<float> out;
  out.reserve(rec.length * 3);
  for (uint64_t j = rec.first_frame; j < rec.first_frame + rec.length; ++j) {
    const float* s = store.frame(j).state();
    for (int d = 0; d < 3; ++d) {
      if (d >= dims) {
        out.push_back(0.0f);  // a planar task (PushT's agent x, y) lies in z = 0
        continue;
      }
      const double sd = ds.state_stats.std[static_cast<size_t>(d)];
      out.push_back(static_cast<float>((s[d] - ds.state_stats.mean[static_cast<size_t>(d)]) / (sd > 1e-9 ? sd : 1.0)));
    }
  }
  return out;
}

std::vector<float> ResamplePath(const std::vector<float>& path) {
  std::vector<float> out(kTrajectoryPoints * 3, 0.0f);
  const size_t n = path.size() / 3;
  if (n == 0) return out;
  std::vector<double> arc(n, 0.0);
  for (size_t i = 1; i < n; ++i) {
    double d = 0;
    for (int k = 0; k < 3; ++k) d += std::pow(path[i * 3 + k] - path[(i - 1) * 3 + k], 2);
    arc[i] = arc[i - 1] + std::sqrt(d);
  }
  const double total = arc[n - 1];
  size_t seg = 0;
  for (int p = 0; p < kTrajectoryPoints; ++p) {
    const double target = total * p / (kTrajectoryPoints - 1);
    while (seg + 1 < n - 1 && arc[seg + 1] < target) ++seg;
    const size_t nxt = std::min(seg + 1, n - 1);
    const double span = arc[nxt] - arc[seg];
    const double t = span > 0 ? std::clamp((target - arc[seg]) / span, 0.0, 1.0) : 0.0;
    for (int k = 0; k < 3; ++k) {
      out[static_cast<size_t>(p * 3 + k)] = static_cast<float>(path[seg * 3 + k] * (1 - t) + path[nxt * 3 + k] * t);
    }
  }
  return out;
}

namespace {

using PathMatrix = Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>;

// Brute force on purpose: paths have tens to hundreds of points, where building a kd-tree per
// pair (PCL's, as this once did) costs more than all n x m distances (bench_chamfer: 57x).
double MeanNearest(const Eigen::Map<const PathMatrix>& from, const Eigen::Map<const PathMatrix>& to) {
  double sum = 0;
  for (Eigen::Index i = 0; i < from.rows(); ++i) {
    sum += std::sqrt(static_cast<double>((to.rowwise() - from.row(i)).rowwise().squaredNorm().minCoeff()));
  }
  return sum / static_cast<double>(from.rows());
}

}  // namespace

double ChamferDistance(const std::vector<float>& a, const std::vector<float>& b) {
  if (a.size() < 3 || b.size() < 3) Fail("ChamferDistance: empty path");
  const Eigen::Map<const PathMatrix> ma(a.data(), static_cast<Eigen::Index>(a.size() / 3), 3);
  const Eigen::Map<const PathMatrix> mb(b.data(), static_cast<Eigen::Index>(b.size() / 3), 3);
  return MeanNearest(ma, mb) + MeanNearest(mb, ma);
}

}  // namespace vlaf::index
