// `vlaf ingest zarr`: a replay buffer in Diffusion Policy's Zarr layout (data/<array> with one
// row per frame, meta/episode_ends), mapped to store fields by a format: zarr dataset config.
#include <fmt/format.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "ingest/dataset_config.h"
#include "ingest/decoded_batch.h"
#include "ingest/ingest.h"
#include "ingest/zarr_array.h"
#include "util/config_dir.h"
#include "util/error.h"
#include "util/mpi_world.h"
#include "util/ordered_parallel.h"
#include "util/progress.h"
#include "util/utf8.h"

namespace vlaf::ingest {

namespace fs = std::filesystem;

namespace {

// Episodes decoded per parallel work item: enough that a chunk shared by neighbours is rarely
// decompressed twice, few enough that the images of ~threads + 1 items fit in memory.
constexpr size_t kEpisodesPerItem = 8;

struct OpenedZarr {
  fs::path dir;
  std::string name;
  DatasetConfig config;
  std::vector<int64_t> ends;  // exclusive end row of each episode
  std::optional<ZarrArray> action, state;
  std::vector<ZarrArray> cameras, fields;
};

// The store stem: "pusht_cchi_v7_replay" for ".../pusht_cchi_v7_replay.zarr".
std::string StemOf(const fs::path& dir) {
  fs::path p = fs::weakly_canonical(dir);
  if (p.filename().empty()) p = p.parent_path();
  return p.extension() == ".zarr" ? p.stem().string() : p.filename().string();
}

DatasetConfig FindZarrConfig(const ZarrOptions& opt, const std::string& stem) {
  if (!opt.config.empty()) {
    DatasetConfig c = LoadDatasetConfig(opt.config);
    if (c.format != DatasetConfig::Format::kZarr) Fail("{}: not a format: zarr config", opt.config.string());
    return c;
  }
  const fs::path config_dir = (opt.config_dir.empty() ? DefaultConfigDir() : opt.config_dir) / "datasets";
  if (auto found = FindDatasetConfig(config_dir, stem, DatasetConfig::Format::kZarr)) return *found;
  Fail(
      "{}: no format: zarr dataset config for \"{}\" in {}; write one (see "
      "configs/datasets/README.md) and pass --config",
      opt.dir.string(), stem, config_dir.string());
}

// Opens the array `key` and checks that it has one row per frame.
ZarrArray OpenFrameArray(const OpenedZarr& d, const std::string& key) {
  ZarrArray a = ZarrArray::Open(d.dir / key);
  if (a.rows() != d.ends.back()) {
    Fail("{}: {} rows, but meta episode_ends ends at frame {}", (d.dir / key).string(), a.rows(), d.ends.back());
  }
  return a;
}

void ReadEpisodeEnds(OpenedZarr* d) {
  const ZarrArray ends = ZarrArray::Open(d->dir / d->config.episode_ends_key);
  if (ends.row_elements() != 1) Fail("{}: episode_ends is not one-dimensional", ends.dir().string());
  d->ends = ends.ReadInts(0, ends.rows());
  if (d->ends.empty()) Fail("{}: no episodes", ends.dir().string());
  for (size_t i = 0; i < d->ends.size(); ++i) {
    const int64_t start = i == 0 ? 0 : d->ends[i - 1];
    if (d->ends[i] <= start) {
      Fail("{}: episode {} ends at {}, not after its start {}", ends.dir().string(), i, d->ends[i], start);
    }
  }
}

OpenedZarr OpenZarr(const ZarrOptions& opt) {
  OpenedZarr d;
  d.dir = opt.dir;
  if (!fs::exists(d.dir / ".zgroup")) Fail("{}: no .zgroup: not a Zarr v2 group", d.dir.string());
  d.name = opt.name.empty() ? StemOf(d.dir) : opt.name;
  d.config = FindZarrConfig(opt, StemOf(d.dir));
  const DatasetConfig& c = d.config;
  ReadEpisodeEnds(&d);
  d.action = OpenFrameArray(d, c.action_keys[0]);
  if (d.action->row_elements() != static_cast<int64_t>(c.action_names.size())) {
    Fail("{}: rows of {} values, the config names {}", d.action->dir().string(), d.action->row_elements(),
         c.action_names.size());
  }
  if (!c.state_keys.empty()) {
    d.state = OpenFrameArray(d, c.state_keys[0]);
    const int64_t end = c.state_end < 0 ? d.state->row_elements() : c.state_end;
    if (end > d.state->row_elements() || end - c.state_begin != static_cast<int64_t>(c.state_names.size())) {
      Fail("{}: rows of {} values cannot give the config's {} state names (columns [{}, {}))", d.state->dir().string(),
           d.state->row_elements(), c.state_names.size(), c.state_begin, end);
    }
  }
  for (const auto& cam : c.cameras) {
    d.cameras.push_back(OpenFrameArray(d, cam.key));
    const std::vector<int64_t>& s = d.cameras.back().shape();
    if (s.size() != 4 || (s[3] != 1 && s[3] != 3) || s[1] <= 0 || s[2] <= 0) {
      Fail("{}: shape [{}] is not frames x height x width x (1 or 3)", d.cameras.back().dir().string(),
           fmt::join(s, ", "));
    }
  }
  for (const auto& f : c.episode_fields) d.fields.push_back(OpenFrameArray(d, f.key));
  return d;
}

store::DatasetSpec SpecOf(const OpenedZarr& d) {
  store::DatasetSpec spec;
  spec.name = d.name;
  spec.source_format = "zarr";
  spec.source_version = "2";
  spec.source_path = fs::weakly_canonical(d.dir).string();
  spec.fps = d.config.fps;
  spec.action_names = d.config.action_names;
  spec.state_names = d.config.state_names;
  for (size_t i = 0; i < d.cameras.size(); ++i) {
    const auto& s = d.cameras[i].shape();
    spec.cameras.push_back(
        {d.config.cameras[i].name, static_cast<int>(s[1]), static_cast<int>(s[2]), static_cast<int>(s[3]), "png"});
  }
  return spec;
}

// Frame `row` of an image array (values 0..255, any numeric dtype) as PNG bytes.
std::string EncodePng(const ZarrArray& a, const float* px, int64_t row) {
  const int h = static_cast<int>(a.shape()[1]), w = static_cast<int>(a.shape()[2]), ch = static_cast<int>(a.shape()[3]);
  cv::Mat img(h, w, ch == 3 ? CV_8UC3 : CV_8UC1);
  for (int64_t k = 0; k < a.row_elements(); ++k) {
    const float v = px[k];
    if (!(v >= 0.0f && v <= 255.0f)) Fail("{} row {}: pixel {} is {}, outside 0..255", a.dir().string(), row, k, v);
    img.data[k] = static_cast<uint8_t>(std::lround(v));
  }
  if (ch == 3) cv::cvtColor(img, img, cv::COLOR_RGB2BGR);  // imencode takes OpenCV's BGR order
  std::vector<uint8_t> png;
  if (!cv::imencode(".png", img, png)) Fail("{} row {}: PNG encoding failed", a.dir().string(), row);
  return std::string(png.begin(), png.end());
}

// Rows [begin, end) of a frame array, read once per work item.
struct Rows {
  int64_t begin = 0;
  std::vector<float> values;
  int64_t width = 0;
  const float* row(int64_t r) const { return values.data() + (r - begin) * width; }
};

Rows ReadRowsOf(const ZarrArray& a, int64_t begin, int64_t end) {
  return {begin, a.ReadFloats(begin, end), a.row_elements()};
}

void AppendFinite(const Rows& rows, int64_t r, int64_t from, int64_t to, const ZarrArray& a, std::vector<float>* out) {
  for (int64_t k = from; k < to; ++k) {
    const float v = rows.row(r)[k];
    if (!std::isfinite(v)) Fail("{} row {}: value {} is {}", a.dir().string(), r, k, v);
    out->push_back(v);
  }
}

store::EpisodeData DecodeEpisode(const OpenedZarr& d, const ZarrOptions& opt, size_t ep, const Rows& action,
                                 const Rows* state, const std::vector<Rows>& cams, const std::vector<Rows>& fields) {
  const DatasetConfig& c = d.config;
  const int64_t begin = ep == 0 ? 0 : d.ends[ep - 1], end = d.ends[ep];
  store::EpisodeData e;
  e.source_file = fs::weakly_canonical(d.dir).string();
  e.source_record = static_cast<uint64_t>(begin);
  e.task = c.task_text;
  nlohmann::json meta{{"episode_index", ep}};
  for (size_t f = 0; f < fields.size(); ++f) {
    meta[c.episode_fields[f].name] = std::vector<float>(fields[f].row(begin), fields[f].row(begin) + fields[f].width);
  }
  e.metadata = meta.dump();
  const std::string& instruction = opt.instruction.empty() ? c.task_text : opt.instruction;
  if (!IsUtf8(instruction)) Fail("{}: the instruction is not valid UTF-8", d.dir.string());
  for (int64_t r = begin; r < end; ++r) {
    AppendFinite(action, r, 0, action.width, *d.action, &e.actions);
    if (state != nullptr) {
      AppendFinite(*state, r, c.state_begin, c.state_end < 0 ? state->width : c.state_end, *d.state, &e.states);
    }
    e.rewards.push_back(0.0f);  // a replay buffer records no reward
    e.instructions.push_back(instruction);
    e.flags.push_back((r == begin ? store::kIsFirst : 0u) | (r + 1 == end ? store::kIsLast : 0u));
    for (size_t k = 0; k < cams.size(); ++k) e.images.push_back(EncodePng(d.cameras[k], cams[k].row(r), r));
  }
  return e;
}

// Episodes [first, last): every array's rows read once, then one episode at a time.
DecodedBatch DecodeEpisodes(const OpenedZarr& d, const ZarrOptions& opt, size_t first, size_t last) {
  const int64_t begin = first == 0 ? 0 : d.ends[first - 1], end = d.ends[last - 1];
  const Rows action = ReadRowsOf(*d.action, begin, end);
  std::optional<Rows> state;
  if (d.state) state = ReadRowsOf(*d.state, begin, end);
  std::vector<Rows> cams, fields;
  for (const auto& a : d.cameras) cams.push_back(ReadRowsOf(a, begin, end));
  for (const auto& a : d.fields) fields.push_back(ReadRowsOf(a, begin, end));
  DecodedBatch out;
  for (size_t ep = first; ep < last; ++ep) {
    try {
      out.episodes.push_back(DecodeEpisode(d, opt, ep, action, state ? &*state : nullptr, cams, fields));
    } catch (const Error& err) {
      std::string why = fmt::format("episode {}: {}", ep, err.what());
      if (!opt.skip_bad_episodes) throw Error(why);
      out.skipped.push_back(why);
    }
  }
  return out;
}

}  // namespace

IngestSummary IngestZarr(const ZarrOptions& opt, store::StoreWriter* writer) {
  const OpenedZarr d = OpenZarr(opt);
  const store::DatasetSpec spec = SpecOf(d);
  const uint32_t dataset = writer->AddDataset(spec);
  IngestSummary summary;
  summary.dataset = spec.name;
  summary.config = d.config.file;
  const size_t items = (d.ends.size() + kEpisodesPerItem - 1) / kEpisodesPerItem;
  auto first_of = [&](size_t i) { return std::min(d.ends.size(), i * kEpisodesPerItem); };
  std::vector<uint64_t> frames;
  for (size_t i = 0; i < items; ++i) {
    const int64_t begin = first_of(i) == 0 ? 0 : d.ends[first_of(i) - 1];
    frames.push_back(static_cast<uint64_t>(d.ends[first_of(i + 1) - 1] - begin));
  }
  const std::pair<size_t, size_t> range = BalancedRange(frames, opt.share.part, opt.share.parts);
  const size_t lo = range.first, hi = range.second;
  Progress progress("ingest " + spec.name, first_of(hi) - first_of(lo));
  std::function<DecodedBatch(size_t)> decode = [&](size_t i) {
    return DecodeEpisodes(d, opt, first_of(lo + i), first_of(lo + i + 1));
  };
  std::function<void(size_t, DecodedBatch &&)> add = [&](size_t, DecodedBatch&& batch) {
    AddBatch(std::move(batch), dataset, writer, &summary, &progress);
  };
  OrderedParallel(hi - lo, opt.threads, decode, add);
  summary.files.push_back(d.dir);
  return summary;
}

}  // namespace vlaf::ingest
