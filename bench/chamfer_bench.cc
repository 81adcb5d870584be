// bench/chamfer: the symmetric Chamfer distance that rescores boundary and mismatch candidates,
// as index::ChamferDistance computes it (all point pairs, Eigen) against the PCL kd-tree per pair
// it replaced (the baseline, here only), on random-walk paths of the lengths the stores have:
// 45 steps (tabletop), 150 (PushT), 500 (a long OXE episode). Both give the same distance.
//
// usage: bench_chamfer [--json] [--pairs N]   (default 2,000 pairs per length)
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <cmath>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include "bench/bench_util.h"
#include "index/trajectory_embedding.h"

using namespace vlaf;

namespace {

std::vector<float> RandomWalk(std::mt19937& rng, int points) {
  std::normal_distribution<float> step(0, 0.1f);
  std::vector<float> p(static_cast<size_t>(points) * 3);
  for (size_t i = 3; i < p.size(); ++i) p[i] = p[i - 3] + step(rng);
  return p;
}

pcl::PointCloud<pcl::PointXYZ>::Ptr Cloud(const std::vector<float>& v) {
  auto c = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  for (size_t i = 0; i + 2 < v.size(); i += 3) c->push_back(pcl::PointXYZ(v[i], v[i + 1], v[i + 2]));
  return c;
}

double KdMeanNearest(const pcl::PointCloud<pcl::PointXYZ>::Ptr& from, const pcl::KdTreeFLANN<pcl::PointXYZ>& to) {
  std::vector<int> idx(1);
  std::vector<float> sq(1);
  double sum = 0;
  for (const auto& p : from->points) {
    to.nearestKSearch(p, 1, idx, sq);
    sum += std::sqrt(sq[0]);
  }
  return sum / static_cast<double>(from->size());
}

double KdChamfer(const std::vector<float>& a, const std::vector<float>& b) {
  auto ca = Cloud(a), cb = Cloud(b);
  pcl::KdTreeFLANN<pcl::PointXYZ> ta, tb;
  ta.setInputCloud(ca);
  tb.setInputCloud(cb);
  return KdMeanNearest(ca, tb) + KdMeanNearest(cb, ta);
}

}  // namespace

int main(int argc, char** argv) {
  bool as_json = false;
  int pairs = 2000;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--json")
      as_json = true;
    else if (a == "--pairs" && i + 1 < argc)
      pairs = std::stoi(argv[++i]);
    else {
      std::cerr << "usage: bench_chamfer [--json] [--pairs N]\n";
      return 2;
    }
  }
  nlohmann::json rows = nlohmann::json::array();
  double worst_gap = 0;
  for (int points : {45, 150, 500}) {
    std::mt19937 rng(static_cast<unsigned>(points));
    std::vector<std::vector<float>> paths;
    for (int i = 0; i < 64; ++i) paths.push_back(RandomWalk(rng, points));
    double sum_exact = 0, sum_kd = 0;
    const double t_exact = bench::BestSeconds(3, [&] {
      sum_exact = 0;
      for (int i = 0; i < pairs; ++i) sum_exact += index::ChamferDistance(paths[i % 64], paths[(i * 7 + 1) % 64]);
    });
    const double t_kd = bench::BestSeconds(3, [&] {
      sum_kd = 0;
      for (int i = 0; i < pairs; ++i) sum_kd += KdChamfer(paths[i % 64], paths[(i * 7 + 1) % 64]);
    });
    worst_gap = std::max(worst_gap, std::abs(sum_exact - sum_kd) / std::max(1e-12, std::abs(sum_kd)));
    rows.push_back({{"points", points},
                    {"pairs", pairs},
                    {"exact_pairs_per_second", pairs / t_exact},
                    {"pcl_kdtree_pairs_per_second", pairs / t_kd},
                    {"speedup", t_kd / t_exact},
                    {"mean_distance", sum_exact / pairs}});
  }
  if (as_json) {
    std::cout << nlohmann::json{{"bench", "chamfer"}, {"rows", rows}, {"relative_difference", worst_gap}}.dump(2)
              << "\n";
  } else {
    fmt::print("chamfer: {} pairs per path length; baseline: a PCL kd-tree per pair (the former method)\n", pairs);
    for (const auto& r : rows) {
      fmt::print("  {:4d} points   exact {:9.0f} pairs/s   kd-tree {:9.0f} pairs/s   {:5.1f}x\n",
                 r["points"].get<int>(), r["exact_pairs_per_second"].get<double>(),
                 r["pcl_kdtree_pairs_per_second"].get<double>(), r["speedup"].get<double>());
    }
    fmt::print("  largest relative difference of the summed distances: {:.2e}\n", worst_gap);
  }
  return worst_gap < 1e-5 ? 0 : 1;
}
