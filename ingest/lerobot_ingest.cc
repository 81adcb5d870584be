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
void AppendVector(const DataFile& f, const parquet::Column& c, size_t row, size_t width,
                  const std::string& key, std::vector<float>* out) {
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

DataFile OpenDataFile(const LerobotDataset& ds, const fs::path& path,
                      const std::vector<std::string>& image_keys) {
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
  for (const char* key : {"episode_index", "frame_index", "action", "observation.state",
                          "timestamp", "next.reward", "next.done", "task_index", "index"}) {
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

}  // namespace

IngestSummary IngestLerobot(const LerobotOptions& opt, store::StoreWriter* writer) {
  LerobotDataset ds = ReadLerobotDataset(opt.dir);
  const LerobotFeature* action = ds.feature("action");
  if (action == nullptr) Fail("{}: meta/info.json has no action feature", opt.dir.string());
  const LerobotFeature* state = ds.feature("observation.state");

  std::vector<const LerobotFeature*> cameras;
  const bool no_cameras = opt.cameras.size() == 1 && opt.cameras[0] == "none";
  for (const auto& f : ds.features) {
    if (!f.is_camera() || no_cameras) continue;
    if (opt.cameras.empty() ||
        std::find(opt.cameras.begin(), opt.cameras.end(), f.key) != opt.cameras.end()) {
      cameras.push_back(&f);
    }
  }
  if (!no_cameras) {
    for (const auto& want : opt.cameras) {
      const LerobotFeature* f = ds.feature(want);
      if (f == nullptr || !f->is_camera()) {
        std::string have;
        for (const auto& g : ds.features) {
          if (g.is_camera()) have += (have.empty() ? "" : ", ") + g.key;
        }
        Fail("{}: no camera \"{}\" (cameras: {})", opt.dir.string(), want,
             have.empty() ? "none" : have);
      }
    }
  }
  std::vector<std::string> image_keys;
  for (const auto* c : cameras) {
    if (c->dtype == "image") image_keys.push_back(c->key);
  }

  // Group the episodes by data file, in episode order, and open files one at a time.
  std::vector<std::pair<fs::path, std::vector<const LerobotEpisode*>>> files;
  for (const auto& e : ds.episodes) {
    if (files.empty() || files.back().first != e.data_file) files.push_back({e.data_file, {}});
    files.back().second.push_back(&e);
  }

  store::DatasetSpec spec;
  spec.name = opt.name.empty() ? fs::weakly_canonical(opt.dir).filename().string() : opt.name;
  spec.source_format = "lerobot";
  spec.source_version = ds.version;
  spec.source_path = fs::weakly_canonical(opt.dir).string();
  spec.fps = ds.fps;
  spec.action_names = DimNames(*action, "action_");
  if (state != nullptr) spec.state_names = DimNames(*state, "state_");
  if (files.empty()) Fail("{}: the dataset has no episodes", opt.dir.string());
  std::unique_ptr<DataFile> first;  // for the image codec, read from the first frame
  for (const auto* c : cameras) {
    std::string codec = opt.video_codec;
    if (c->dtype == "image") {
      if (!first && !files.empty()) {
        first = std::make_unique<DataFile>(OpenDataFile(ds, files[0].first, image_keys));
      }
      const parquet::Column* col = first ? first->get(c->key) : nullptr;
      codec = col != nullptr && !col->bytes.empty() ? DetectImageCodec(col->bytes[0]) : "";
      if (codec.empty()) {
        Fail("{}: image column {} holds neither PNG nor JPEG bytes", files[0].first.string(),
             c->key);
      }
    }
    spec.cameras.push_back({c->key, c->height(), c->width(), c->channels(), codec});
  }
  first.reset();
  const uint32_t dataset = writer->AddDataset(spec);
  const size_t a_dim = spec.action_names.size(), s_dim = spec.state_names.size();

  IngestSummary summary;
  summary.dataset = spec.name;
  FrameEncoding encoding{opt.video_codec, opt.jpeg_quality};
  Progress progress("ingest " + spec.name, ds.episodes.size());
  // Data files decode in parallel; episodes are added in file order, so the store is the same
  // whatever the thread count.
  std::function<DecodedBatch(size_t)> decode = [&](size_t fi) {
    const fs::path& path = files[fi].first;
    DecodedBatch out;
    std::map<fs::path, std::unique_ptr<VideoReader>> videos;
    DataFile data = OpenDataFile(ds, path, image_keys);
    const parquet::Column& ep_col = *data.get("episode_index");
    const parquet::Column& frame_col = *data.get("frame_index");
    std::map<int64_t, std::vector<std::pair<int64_t, size_t>>> rows;  // episode -> (frame, row)
    for (size_t r = 0; r < ep_col.rows(); ++r) {
      rows[IntCell(data, ep_col, r, "episode_index")].push_back(
          {IntCell(data, frame_col, r, "frame_index"), r});
    }
    for (const LerobotEpisode* ep : files[fi].second) {
      const std::string where = fmt::format("{} episode {}", path.string(), ep->index);
      try {
        auto it = rows.find(ep->index);
        if (it == rows.end()) Fail("{}: no rows", where);
        auto& er = it->second;
        std::sort(er.begin(), er.end());
        if (static_cast<int64_t>(er.size()) != ep->length) {
          Fail("{}: {} rows, the episodes metadata says length {}", where, er.size(), ep->length);
        }
        store::EpisodeData e;
        e.source_file = fs::weakly_canonical(path).string();
        e.source_record = er[0].second;
        e.metadata = nlohmann::json{{"episode_index", ep->index}, {"tasks", ep->tasks}}.dump();
        for (size_t t = 0; t < er.size(); ++t) {
          const size_t r = er[t].second;
          if (er[t].first != static_cast<int64_t>(t)) {
            Fail("{} row {}: frame_index {} where {} was expected", path.string(), r, er[t].first, t);
          }
          if (const auto* idx = data.get("index"); idx != nullptr && ep->from_index >= 0) {
            int64_t global = IntCell(data, *idx, r, "index");
            if (global != ep->from_index + static_cast<int64_t>(t)) {
              Fail("{} row {}: index {} is outside the episode's range [{}, {})", path.string(),
                   r, global, ep->from_index, ep->to_index);
            }
          }
          AppendVector(data, *data.get("action"), r, a_dim, "action", &e.actions);
          if (state != nullptr) {
            AppendVector(data, *data.get("observation.state"), r, s_dim, "observation.state",
                         &e.states);
          }
          const auto* reward = data.get("next.reward");
          e.rewards.push_back(reward ? static_cast<float>(RealCell(data, *reward, r, "next.reward")) : 0.0f);
          std::string task = ep->tasks.empty() ? "" : ep->tasks[0];
          if (const auto* ti = data.get("task_index")) {
            int64_t k = IntCell(data, *ti, r, "task_index");
            auto tt = ds.tasks.find(k);
            if (tt == ds.tasks.end()) Fail("{} row {}: task_index {} is not in the tasks table", path.string(), r, k);
            task = tt->second;
          }
          if (t == 0) e.task = task;
          e.instructions.push_back(opt.instruction.empty() ? task : opt.instruction);
          uint32_t flags = 0;
          if (t == 0) flags |= store::kIsFirst;
          if (t + 1 == er.size()) {
            flags |= store::kIsLast;
            if (const auto* done = data.get("next.done"); done && IntCell(data, *done, r, "next.done")) {
              flags |= store::kIsTerminal;
            }
          }
          e.flags.push_back(flags);
        }
        for (size_t t = 0; t < er.size(); ++t) {
          if (!IsUtf8(e.instructions[t])) {
            Fail("{} row {}: instruction is not valid UTF-8", path.string(), er[t].second);
          }
        }
        // Images: [step][camera].
        e.images.resize(er.size() * cameras.size());
        for (size_t c = 0; c < cameras.size(); ++c) {
          const LerobotFeature& cam = *cameras[c];
          if (cam.dtype == "image") {
            const parquet::Column& col = *data.get(cam.key);
            for (size_t t = 0; t < er.size(); ++t) {
              const size_t r = er[t].second;
              if (col.row_null[r] || col.row_size(r) != 1 || !col.valid[col.offsets[r]]) {
                Fail("{} row {}: image {} is null", path.string(), r, cam.key);
              }
              const std::string& b = col.bytes[col.offsets[r]];
              std::string problem = ImageProblem(b, spec.cameras[c].codec,
                                                 spec.cameras[c].height, spec.cameras[c].width);
              if (!problem.empty()) Fail("{} row {}: image {}: {}", path.string(), r, cam.key, problem);
              e.images[t * cameras.size() + c] = b;
            }
            continue;
          }
          const LerobotVideoRef& ref = ep->videos.at(cam.key);
          auto& reader = videos[ref.file];
          if (!reader) {
            if (!fs::exists(ref.file)) {
              Fail("{}: the video of camera {} is missing ({}); --cameras none ingests the "
                   "tables alone",
                   where, cam.key, ref.file.string());
            }
            reader = std::make_unique<VideoReader>(ref.file, ds.fps, encoding);
          }
          std::vector<double> times;
          const auto* ts = data.get("timestamp");
          for (size_t t = 0; t < er.size(); ++t) {
            double local = ts ? RealCell(data, *ts, er[t].second, "timestamp")
                              : static_cast<double>(t) / ds.fps;
            times.push_back(ref.from_timestamp + local);
          }
          std::vector<std::string> frames = reader->Frames(times, cam.height(), cam.width());
          for (size_t t = 0; t < er.size(); ++t) e.images[t * cameras.size() + c] = std::move(frames[t]);
        }
        out.episodes.push_back(std::move(e));
      } catch (const Error& err) {
        // Messages from the readers name the file and position; say which episode it was.
        std::string why = fmt::format("episode {}: {}", ep->index, err.what());
        if (!opt.skip_bad_episodes) throw Error(why);
        out.skipped.push_back(why);
      }
    }
    return out;
  };
  std::function<void(size_t, DecodedBatch&&)> add = [&](size_t fi, DecodedBatch&& d) {
    AddBatch(std::move(d), dataset, writer, &summary, &progress);
    summary.files.push_back(files[fi].first);
  };
  OrderedParallel(files.size(), opt.threads, decode, add);
  return summary;
}

}  // namespace vlaf::ingest
