#include "index/visual_embedding.h"

#include <Eigen/Dense>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>

#include "util/error.h"
#include "util/mpi_world.h"
#include "util/ordered_parallel.h"

namespace vlaf::index {

std::vector<float> VisualDescriptor(std::span<const uint8_t> encoded) {
  cv::Mat img = cv::imdecode(cv::Mat(1, static_cast<int>(encoded.size()), CV_8U, const_cast<uint8_t*>(encoded.data())),
                             cv::IMREAD_COLOR);
  if (img.empty()) Fail("image of {} bytes cannot be decoded", encoded.size());
  cv::Mat small;
  cv::resize(img, small, cv::Size(32, 32), 0, 0, cv::INTER_AREA);
  std::vector<float> out;
  out.reserve(kRawVisualDim);
  // HSV histogram, 8 hue x 4 saturation x 4 value bins, summing to 1.
  cv::Mat hsv;
  cv::cvtColor(small, hsv, cv::COLOR_BGR2HSV);
  std::vector<float> hist(128, 0.0f);
  for (int y = 0; y < hsv.rows; ++y) {
    for (int x = 0; x < hsv.cols; ++x) {
      const cv::Vec3b p = hsv.at<cv::Vec3b>(y, x);
      const int h = std::min(7, p[0] * 8 / 180), s = p[1] / 64, v = p[2] / 64;
      hist[static_cast<size_t>(h * 16 + s * 4 + v)] += 1.0f / (32 * 32);
    }
  }
  out.insert(out.end(), hist.begin(), hist.end());
  // An 8x8 Lab thumbnail: the layout of colours in the scene.
  cv::Mat thumb, lab;
  cv::resize(small, thumb, cv::Size(8, 8), 0, 0, cv::INTER_AREA);
  cv::cvtColor(thumb, lab, cv::COLOR_BGR2Lab);
  for (int y = 0; y < 8; ++y) {
    for (int x = 0; x < 8; ++x) {
      const cv::Vec3b p = lab.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) out.push_back(p[c] / 255.0f);
    }
  }
  // HOG on 32x32 grey: 9 blocks x 4 cells x 9 orientations, the shapes and edges.
  thread_local cv::HOGDescriptor hog(cv::Size(32, 32), cv::Size(16, 16), cv::Size(8, 8), cv::Size(8, 8), 9);
  cv::Mat grey;
  cv::cvtColor(small, grey, cv::COLOR_BGR2GRAY);
  std::vector<float> h;
  hog.compute(grey, h);
  if (h.size() != 324) Fail("HOG gave {} values, expected 324", h.size());
  out.insert(out.end(), h.begin(), h.end());
  // Each block to unit length, so that the 324 HOG values do not outweigh the colours by count.
  for (auto [begin, end] : {std::pair{0, 128}, std::pair{128, 320}, std::pair{320, kRawVisualDim}}) {
    double norm = 0;
    for (int i = begin; i < end; ++i)
      norm += static_cast<double>(out[static_cast<size_t>(i)]) * out[static_cast<size_t>(i)];
    norm = std::sqrt(norm);
    for (int i = begin; i < end && norm > 0; ++i) out[static_cast<size_t>(i)] /= static_cast<float>(norm);
  }
  return out;
}

std::vector<float> FrameDescriptor(const store::Store& store, uint64_t j) {
  for (int c = 0; c < store.num_cameras(); ++c) {
    auto img = store.image(j, c);
    if (img.empty()) continue;
    try {
      return VisualDescriptor(img);
    } catch (const Error& e) {
      Fail("{}: frame {} camera {}: {}", store.dir().string(), j,
           store.manifest().schema.cameras[static_cast<size_t>(c)].name, e.what());
    }
  }
  return {};
}

std::vector<uint64_t> PcaSampleFrames(const store::Store& store, size_t pca_sample) {
  std::vector<uint64_t> with;
  for (uint64_t j = 0; j < store.num_frames(); ++j) {
    const store::FrameView f = store.frame(j);
    for (int c = 0; c < store.num_cameras(); ++c) {
      if (f.image_size(c) == 0) continue;
      with.push_back(j);
      break;
    }
  }
  const size_t k = std::min(pca_sample, with.size());
  std::vector<uint64_t> out(k);
  for (size_t i = 0; i < k; ++i) out[i] = with[i * with.size() / k];
  return out;
}

namespace {

// x^T x summed over fixed blocks of 1024 rows in block order, so the result is the same bit for
// bit however many threads and mpirun ranks share the blocks: each rank takes a run of them
// (computed on its threads, one Eigen product each), and every rank adds all blocks in order.
Eigen::MatrixXd BlockedGram(const Eigen::MatrixXd& x) {
  constexpr Eigen::Index kBlock = 1024;
  const Eigen::Index d = x.cols();
  const size_t blocks = static_cast<size_t>((x.rows() + kBlock - 1) / kBlock);
  World& world = World::Get();
  const std::pair<size_t, size_t> range = BalancedRange(std::vector<uint64_t>(blocks, 1), world.rank(), world.size());
  const size_t b0 = range.first, b1 = range.second;
  const int threads = Eigen::nbThreads();
  Eigen::setNbThreads(1);  // the blocks are the parallelism; Eigen's own would reorder the sums
  std::string own;
  std::function<Eigen::MatrixXd(size_t)> gram = [&](size_t i) {
    const Eigen::Index first = static_cast<Eigen::Index>(b0 + i) * kBlock;
    const auto rows = x.middleRows(first, std::min(kBlock, x.rows() - first));
    return Eigen::MatrixXd(rows.transpose() * rows);
  };
  std::function<void(size_t, Eigen::MatrixXd &&)> keep = [&](size_t, Eigen::MatrixXd&& g) {
    own.append(reinterpret_cast<const char*>(g.data()), static_cast<size_t>(g.size()) * sizeof(double));
  };
  OrderedParallel(b1 - b0, world.ThreadsPerRank(), gram, keep);
  Eigen::setNbThreads(threads);
  Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(d, d);
  for (const std::string& part : world.AllGather(own)) {
    const double* g = reinterpret_cast<const double*>(part.data());
    for (size_t at = 0; at < part.size() / sizeof(double); at += static_cast<size_t>(d * d)) {
      sum += Eigen::Map<const Eigen::MatrixXd>(g + at, d, d);
    }
  }
  return sum;
}

}  // namespace

struct VisualProjection::Fit {
  Eigen::RowVectorXd scale, mean;
  std::vector<double> basis;  // kRawVisualDim x dim, row-major
};

VisualProjection::VisualProjection(const std::vector<float>& sample, size_t k, int dim)
    : fit_(std::make_unique<Fit>()), dim_(std::min<int>(dim, kRawVisualDim)) {
  const int raw = kRawVisualDim;
  if (k == 0 || sample.size() != k * raw) Fail("VisualProjection: {} values for {} descriptors", sample.size(), k);
  Eigen::MatrixXd x(static_cast<Eigen::Index>(k), raw);
  for (size_t i = 0; i < k; ++i) {
    for (int c = 0; c < raw; ++c) x(static_cast<Eigen::Index>(i), c) = sample[i * raw + static_cast<size_t>(c)];
  }
  // Blocks are rescaled to a common spread and then weighted, colour first: unscaled, the HOG
  // block varies 25 times more than the colour histogram and neighbours stop sharing objects
  // (measured on the tabletop benchmark: nearest neighbours shared 0.94 objects, as many as
  // random pairs; with this weighting 1.8).
  const std::pair<int, int> blocks[3] = {{0, 128}, {128, 320}, {320, raw}};
  const double weights[3] = {1.0, 0.5, 0.25};
  Eigen::RowVectorXd& scale = fit_->scale;
  scale.resize(raw);
  {
    const Eigen::RowVectorXd m0 = x.colwise().mean();
    for (int b = 0; b < 3; ++b) {
      const auto [lo, hi] = blocks[b];
      const double spread =
          std::sqrt((x.middleCols(lo, hi - lo).rowwise() - m0.segment(lo, hi - lo)).rowwise().squaredNorm().mean());
      scale.segment(lo, hi - lo).setConstant(weights[b] / (spread > 0 ? spread : 1.0));
    }
  }
  x = x.array().rowwise() * scale.array();
  fit_->mean = x.colwise().mean();
  x.rowwise() -= fit_->mean;
  // Not one Eigen product: its OpenMP blocking sums in an order that depends on the thread
  // count, and mpirun ranks bound to one core each must fit the basis one process fits on every
  // core, bit for bit.
  const Eigen::MatrixXd cov = BlockedGram(x) / std::max<double>(1.0, static_cast<double>(k) - 1);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
  // Eigenvalues ascend: the last `dim` columns are the top components. Whitening divides by
  // their spread so no single strong direction dominates; the regulariser (the mean kept
  // eigenvalue) stops it from blowing the weakest, noisiest components up to full weight.
  double kept = 0;
  for (int c = 0; c < dim_; ++c) kept += std::max(eig.eigenvalues()(raw - 1 - c), 0.0);
  const double reg = kept / dim_ + 1e-12;
  fit_->basis.assign(static_cast<size_t>(raw) * static_cast<size_t>(dim_), 0.0);
  for (int c = 0; c < dim_; ++c) {
    const int src = raw - 1 - c;
    const double spread = std::sqrt(std::max(eig.eigenvalues()(src), 0.0) + reg);
    for (int i = 0; i < raw; ++i) {
      fit_->basis[static_cast<size_t>(i) * static_cast<size_t>(dim_) + static_cast<size_t>(c)] =
          eig.eigenvectors()(i, src) / spread;
    }
  }
}

VisualProjection::~VisualProjection() = default;

// Plain loops in a fixed order rather than an Eigen product, whose vectorised summation order can
// depend on where its operands happen to be aligned: an embedding must not depend on which
// process (mpirun rank) computed it.
void VisualProjection::Project(const float* v, float* dst) const {
  const size_t d = static_cast<size_t>(dim_);
  std::vector<double> p(d, 0.0);
  for (int i = 0; i < kRawVisualDim; ++i) {
    const double x = v[i] * fit_->scale(i) - fit_->mean(i);
    const double* row = &fit_->basis[static_cast<size_t>(i) * d];
    for (size_t c = 0; c < d; ++c) p[c] += x * row[c];
  }
  double norm = 0;
  for (double x : p) norm += x * x;
  norm = std::sqrt(norm);
  for (size_t c = 0; c < d; ++c) dst[c] = norm > 0 ? static_cast<float>(p[c] / norm) : 0.0f;
}

}  // namespace vlaf::index
