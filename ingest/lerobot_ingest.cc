#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>

#include "ingest/image_codec.h"
#include "ingest/decoded_batch.h"
#include "ingest/ingest.h"
#include "ingest/lerobot_dataset.h"
#include "ingest/parquet_reader.h"
#include "ingest/video_reader.h"
#include "util/error.h"
#include "util/mpi_world.h"
#include "util/ordered_parallel.h"
#include "util/progress.h"
#include "util/utf8.h"

namespace vlaf::ingest {

namespace fs = std::filesystem;

namespace {

std::vector<std::string> DimNames(const LerobotFeature& f, const std::string& prefix) {
  const int64_t width = f.shape.empty() ? 1 : f.shape[0];
  if (f.shape.size() > 1) Fail("feature {}: shape of {} dims is not a vector", f.key, f.shape.size());
  if (static_cast<int64_t>(f.names.size()) == width) return f.names;
  std::vector<std::string> out;
  for (int64_t i = 0; i < width; ++i) out.push_back(fmt::format("{}{}", prefix, i));
  return out;
}

// The columns of one data file that ingest reads, by feature key.
struct DataFile {
  std::unique_ptr<parquet::ParquetFile> file;
  std::map<std::string, parquet::Column> cols;

  const parquet::Column* get(const std::string& key) const {
    auto it = cols.find(key);
    return it == cols.end() ? nullptr : &it->second;
  }
};

int64_t IntCell(const DataFile& f, const parquet::Column& c, size_t row, const std::string& key) {
  if (c.row_null[row] || c.row_size(row) != 1 || !c.valid[c.offsets[row]]) {
    Fail("{} row {}: {} is null", f.file->path().string(), row, key);
  }
  return c.ints.empty() ? static_cast<int64_t>(c.reals[c.offsets[row]]) : c.ints[c.offsets[row]];
}

double RealCell(const DataFile& f, const parquet::Column& c, size_t row, const std::string& key) {
  if (c.row_null[row] || c.row_size(row) != 1 || !c.valid[c.offsets[row]]) {
    Fail("{} row {}: {} is null", f.file->path().string(), row, key);
  }
  return c.reals.empty() ? static_cast<double>(c.ints[c.offsets[row]]) : c.reals[c.offsets[row]];
}

// Appends row `row` of a vector column (width values, all present and finite) to `out`.
void AppendVector(const DataFile& f, const parquet::Column& c, size_t row, size_t width, const std::string& key,
                  std::vector<float>* out) {
  const std::string where = fmt::format("{} row {}: {}", f.file->path().string(), row, key);
  if (c.row_null[row]) Fail("{} is null", where);
  if (c.row_size(row) != width) Fail("{} has {} values, info.json says {}", where, c.row_size(row), width);
  for (size_t k = 0; k < width; ++k) {
    size_t i = static_cast<size_t>(c.offsets[row]) + k;
    if (!c.valid[i]) Fail("{}[{}] is null", where, k);
    double v = c.reals.empty() ? static_cast<double>(c.ints[i]) : c.reals[i];
    if (!std::isfinite(v)) Fail("{}[{}] is {}", where, k, v);
    out->push_back(static_cast<float>(v));
  }
}

DataFile OpenDataFile(const LerobotDataset& ds, const fs::path& path, const std::vector<std::string>& image_keys) {
  DataFile d;
  d.file = std::make_unique<parquet::ParquetFile>(path);
  const std::vector<std::string> fields = d.file->fields();
  for (const std::string& col : fields) {
    if (ds.feature(col) == nullptr) {
      Fail("{}: column {} is not a feature in meta/info.json", path.string(), col);
    }
  }
  for (const auto& f : ds.features) {
    if (f.dtype == "video") continue;
    if (std::find(fields.begin(), fields.end(), f.key) == fields.end()) {
      Fail("{}: feature {} of meta/info.json has no column", path.string(), f.key);
    }
  }
  for (const char* key : {"episode_index", "frame_index", "action", "observation.state", "timestamp", "next.reward",
                          "next.done", "task_index", "index"}) {
    if (const parquet::Leaf* leaf = d.file->Find(key)) d.cols.emplace(key, d.file->Read(*leaf));
  }
  for (const auto& key : image_keys) {
    const parquet::Leaf* leaf = d.file->Find(key, "bytes");
    if (leaf == nullptr) Fail("{}: image column {} has no bytes member", path.string(), key);
    d.cols.emplace(key, d.file->Read(*leaf));
  }
  for (const char* key : {"episode_index", "frame_index", "action"}) {
    if (d.get(key) == nullptr) Fail("{}: required column {} is missing", path.string(), key);
  }
  return d;
}

// The dataset's metadata, the cameras to ingest and the data files, in episode order.
struct OpenedLerobot {
  LerobotDataset ds;
  const LerobotFeature* state = nullptr;
  std::vector<const LerobotFeature*> cameras;
  std::vector<std::string> image_keys;  // the cameras stored as Parquet image columns
  std::vector<std::pair<fs::path, std::vector<const LerobotEpisode*>>> files;
};

std::vector<const LerobotFeature*> SelectCameras(const LerobotDataset& ds, const LerobotOptions& opt) {
  std::vector<const LerobotFeature*> cameras;
  if (opt.cameras.size() == 1 && opt.cameras[0] == "none") return cameras;
  for (const auto& f : ds.features) {
    if (!f.is_camera()) continue;
    if (opt.cameras.empty() || std::find(opt.cameras.begin(), opt.cameras.end(), f.key) != opt.cameras.end()) {
      cameras.push_back(&f);
    }
  }
  for (const auto& want : opt.cameras) {
    const LerobotFeature* f = ds.feature(want);
    if (f == nullptr || !f->is_camera()) {
      std::string have;
      for (const auto& g : ds.features) {
        if (g.is_camera()) have += (have.empty() ? "" : ", ") + g.key;
      }
      Fail("{}: no camera \"{}\" (cameras: {})", opt.dir.string(), want, have.empty() ? "none" : have);
    }
  }
  return cameras;
}

// Opens the metadata; the dataset must stay where it is (`cameras` and `files` point into it).
void OpenLerobot(const LerobotOptions& opt, OpenedLerobot* d) {
  d->ds = ReadLerobotDataset(opt.dir);
  if (d->ds.feature("action") == nullptr) Fail("{}: meta/info.json has no action feature", opt.dir.string());
  d->state = d->ds.feature("observation.state");
  d->cameras = SelectCameras(d->ds, opt);
  for (const auto* c : d->cameras) {
    if (c->dtype == "image") d->image_keys.push_back(c->key);
  }
  // Episodes grouped by data file, in episode order, so files are opened one at a time.
  for (const auto& e : d->ds.episodes) {
    if (d->files.empty() || d->files.back().first != e.data_file) d->files.push_back({e.data_file, {}});
    d->files.back().second.push_back(&e);
  }
  if (d->files.empty()) Fail("{}: the dataset has no episodes", opt.dir.string());
}

// The store's description of the dataset; an image camera's codec is read from its first frame.
store::DatasetSpec SpecOf(const OpenedLerobot& d, const LerobotOptions& opt) {
  store::DatasetSpec spec;
  spec.name = opt.name.empty() ? fs::weakly_canonical(opt.dir).filename().string() : opt.name;
  spec.source_format = "lerobot";
  spec.source_version = d.ds.version;
  spec.source_path = fs::weakly_canonical(opt.dir).string();
  spec.fps = d.ds.fps;
  spec.action_names = DimNames(*d.ds.feature("action"), "action_");
  if (d.state != nullptr) spec.state_names = DimNames(*d.state, "state_");
  std::unique_ptr<DataFile> first;
  for (const auto* c : d.cameras) {
    std::string codec = opt.video_codec;
    if (c->dtype == "image") {
      if (!first) first = std::make_unique<DataFile>(OpenDataFile(d.ds, d.files[0].first, d.image_keys));
      const parquet::Column* col = first->get(c->key);
      codec = col != nullptr && !col->bytes.empty() ? DetectImageCodec(col->bytes[0]) : "";
      if (codec.empty()) {
        Fail("{}: image column {} holds neither PNG nor JPEG bytes", d.files[0].first.string(), c->key);
      }
    }
    spec.cameras.push_back({c->key, c->height(), c->width(), c->channels(), codec});
  }
  return spec;
}

// One episode's rows of a data file, as (frame_index, row), sorted.
using EpisodeRows = std::vector<std::pair<int64_t, size_t>>;

// The per-step tables of an episode: actions, states, rewards, task, instructions and flags.
void DecodeSteps(const OpenedLerobot& d, const DataFile& data, const LerobotEpisode& ep, const EpisodeRows& er,
                 const store::DatasetSpec& spec, const LerobotOptions& opt, store::EpisodeData* e) {
  const std::string path = data.file->path().string();
  for (size_t t = 0; t < er.size(); ++t) {
    const size_t r = er[t].second;
    if (er[t].first != static_cast<int64_t>(t)) {
      Fail("{} row {}: frame_index {} where {} was expected", path, r, er[t].first, t);
    }
    if (const auto* idx = data.get("index"); idx != nullptr && ep.from_index >= 0) {
      const int64_t global = IntCell(data, *idx, r, "index");
      if (global != ep.from_index + static_cast<int64_t>(t)) {
        Fail("{} row {}: index {} is outside the episode's range [{}, {})", path, r, global, ep.from_index,
             ep.to_index);
      }
    }
    AppendVector(data, *data.get("action"), r, spec.action_names.size(), "action", &e->actions);
    if (d.state != nullptr) {
      AppendVector(data, *data.get("observation.state"), r, spec.state_names.size(), "observation.state", &e->states);
    }
    const auto* reward = data.get("next.reward");
    e->rewards.push_back(reward ? static_cast<float>(RealCell(data, *reward, r, "next.reward")) : 0.0f);
    std::string task = ep.tasks.empty() ? "" : ep.tasks[0];
    if (const auto* ti = data.get("task_index")) {
      const int64_t k = IntCell(data, *ti, r, "task_index");
      auto tt = d.ds.tasks.find(k);
      if (tt == d.ds.tasks.end()) Fail("{} row {}: task_index {} is not in the tasks table", path, r, k);
      task = tt->second;
    }
    if (t == 0) e->task = task;
    e->instructions.push_back(opt.instruction.empty() ? task : opt.instruction);
    if (!IsUtf8(e->instructions.back())) Fail("{} row {}: instruction is not valid UTF-8", path, r);
    uint32_t flags = 0;
    if (t == 0) flags |= store::kIsFirst;
    if (t + 1 == er.size()) {
      flags |= store::kIsLast;
      if (const auto* done = data.get("next.done"); done && IntCell(data, *done, r, "next.done")) {
        flags |= store::kIsTerminal;
      }
    }
    e->flags.push_back(flags);
  }
}

// The episode's images, [step][camera]: Parquet image bytes checked and kept, video frames
// decoded at each step's timestamp.
void DecodeImages(const OpenedLerobot& d, const DataFile& data, const LerobotEpisode& ep, const EpisodeRows& er,
                  const store::DatasetSpec& spec, const FrameEncoding& encoding,
                  std::map<fs::path, std::unique_ptr<VideoReader>>* videos, store::EpisodeData* e) {
  const std::string path = data.file->path().string();
  const size_t n_cams = d.cameras.size();
  e->images.resize(er.size() * n_cams);
  for (size_t c = 0; c < n_cams; ++c) {
    const LerobotFeature& cam = *d.cameras[c];
    if (cam.dtype == "image") {
      const parquet::Column& col = *data.get(cam.key);
      for (size_t t = 0; t < er.size(); ++t) {
        const size_t r = er[t].second;
        if (col.row_null[r] || col.row_size(r) != 1 || !col.valid[col.offsets[r]]) {
          Fail("{} row {}: image {} is null", path, r, cam.key);
        }
        const std::string& b = col.bytes[col.offsets[r]];
        const std::string problem =
            ImageProblem(b, spec.cameras[c].codec, spec.cameras[c].height, spec.cameras[c].width);
        if (!problem.empty()) Fail("{} row {}: image {}: {}", path, r, cam.key, problem);
        e->images[t * n_cams + c] = b;
      }
      continue;
    }
    const LerobotVideoRef& ref = ep.videos.at(cam.key);
    auto& reader = (*videos)[ref.file];
    if (!reader) {
      if (!fs::exists(ref.file)) {
        Fail("{} episode {}: the video of camera {} is missing ({}); --cameras none ingests the tables alone", path,
             ep.index, cam.key, ref.file.string());
      }
      reader = std::make_unique<VideoReader>(ref.file, d.ds.fps, encoding);
    }
    std::vector<double> times;
    const auto* ts = data.get("timestamp");
    for (size_t t = 0; t < er.size(); ++t) {
      const double local = ts ? RealCell(data, *ts, er[t].second, "timestamp") : static_cast<double>(t) / d.ds.fps;
      times.push_back(ref.from_timestamp + local);
    }
    std::vector<std::string> frames = reader->Frames(times, cam.height(), cam.width());
    for (size_t t = 0; t < er.size(); ++t) e->images[t * n_cams + c] = std::move(frames[t]);
  }
}

// Every episode of data file `fi`; a bad one is skipped and listed when the options say so.
DecodedBatch DecodeFile(const OpenedLerobot& d, size_t fi, const store::DatasetSpec& spec, const LerobotOptions& opt) {
  const fs::path& path = d.files[fi].first;
  const FrameEncoding encoding{opt.video_codec, opt.jpeg_quality};
  DecodedBatch out;
  std::map<fs::path, std::unique_ptr<VideoReader>> videos;
  const DataFile data = OpenDataFile(d.ds, path, d.image_keys);
  const parquet::Column& ep_col = *data.get("episode_index");
  const parquet::Column& frame_col = *data.get("frame_index");
  std::map<int64_t, EpisodeRows> rows;
  for (size_t r = 0; r < ep_col.rows(); ++r) {
    rows[IntCell(data, ep_col, r, "episode_index")].push_back({IntCell(data, frame_col, r, "frame_index"), r});
  }
  for (const LerobotEpisode* ep : d.files[fi].second) {
    try {
      auto it = rows.find(ep->index);
      if (it == rows.end()) Fail("{} episode {}: no rows", path.string(), ep->index);
      EpisodeRows& er = it->second;
      std::sort(er.begin(), er.end());
      if (static_cast<int64_t>(er.size()) != ep->length) {
        Fail("{} episode {}: {} rows, the episodes metadata says length {}", path.string(), ep->index, er.size(),
             ep->length);
      }
      store::EpisodeData e;
      e.source_file = fs::weakly_canonical(path).string();
      e.source_record = er[0].second;
      e.metadata = nlohmann::json{{"episode_index", ep->index}, {"tasks", ep->tasks}}.dump();
      DecodeSteps(d, data, *ep, er, spec, opt, &e);
      DecodeImages(d, data, *ep, er, spec, encoding, &videos, &e);
      out.episodes.push_back(std::move(e));
    } catch (const Error& err) {
      // Messages from the readers name the file and position; say which episode it was.
      std::string why = fmt::format("episode {}: {}", ep->index, err.what());
      if (!opt.skip_bad_episodes) throw Error(why);
      out.skipped.push_back(why);
    }
  }
  return out;
}

}  // namespace

IngestSummary IngestLerobot(const LerobotOptions& opt, store::StoreWriter* writer) {
  OpenedLerobot d;
  OpenLerobot(opt, &d);
  const store::DatasetSpec spec = SpecOf(d, opt);
  const uint32_t dataset = writer->AddDataset(spec);
  IngestSummary summary;
  summary.dataset = spec.name;
  std::vector<uint64_t> bytes;
  for (const auto& f : d.files) bytes.push_back(fs::file_size(f.first));
  const std::pair<size_t, size_t> range = BalancedRange(bytes, opt.share.part, opt.share.parts);
  const size_t lo = range.first, hi = range.second;
  Progress progress("ingest " + spec.name, opt.share.parts == 1 ? d.ds.episodes.size() : 0);
  // Data files decode in parallel; episodes are added in file order, so the store is the same
  // whatever the thread count.
  std::function<DecodedBatch(size_t)> decode = [&](size_t i) { return DecodeFile(d, lo + i, spec, opt); };
  std::function<void(size_t, DecodedBatch &&)> add = [&](size_t i, DecodedBatch&& batch) {
    AddBatch(std::move(batch), dataset, writer, &summary, &progress);
    summary.files.push_back(d.files[lo + i].first);
  };
  OrderedParallel(hi - lo, opt.threads, decode, add);
  return summary;
}

}  // namespace vlaf::ingest
