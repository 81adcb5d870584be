#include <fmt/format.h>

#include <map>

#include "index/result_json.h"
#include "splits/splits.h"
#include "util/json_fields.h"
#include "util/atomic_dir.h"
#include "util/error.h"
#include "util/file_writer.h"
#include "util/hash.h"
#include "util/npy.h"

namespace vlaf::splits {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Files go into the temporary directory and into the listing splits.json keeps of them.
class OutputFiles {
 public:
  explicit OutputFiles(const fs::path& root) : root_(root) {}
  void Write(const std::string& name, const std::string& bytes) {
    fs::create_directories((root_ / name).parent_path());
    FileWriter w(root_ / name);
    w.Append(bytes);
    w.Close();
    listing_.push_back(
        {{"name", name}, {"bytes", bytes.size()}, {"xxh64", HexDigest(Hash64(bytes.data(), bytes.size()))}});
  }
  void WriteIds(const std::string& stem, const std::vector<uint64_t>& ids) {
    Write(stem + ".json", json(ids).dump() + "\n");
    Write(stem + ".npy", NpyInt64(std::vector<int64_t>(ids.begin(), ids.end()), {ids.size()}));
  }
  const json& listing() const { return listing_; }

 private:
  fs::path root_;
  json listing_ = json::array();
};

// A JSON array with one element per line: readable, diffable, and compact for long lists.
std::string LinePerElement(const json& array) {
  std::string out = "[";
  for (size_t i = 0; i < array.size(); ++i) out += (i ? ",\n " : "\n ") + array[i].dump();
  return out + (array.empty() ? "]\n" : "\n]\n");
}

json MemberJson(const index::BoundaryMember& m, Split split) {
  json j = index::ToJson(m);
  j["split"] = kSplitNames[split];
  return j;
}

// Each source's episodes in its own terms: LeRobot episode_index values, RLDS (shard, record).
json SourceIds(const store::Store& store, const Splits& splits, uint32_t d) {
  const store::DatasetSpec& spec = store.manifest().datasets[d].spec;
  const bool lerobot = spec.source_format == "lerobot";
  json per_split = json::object();
  for (int s = 0; s < 3; ++s) {
    for (int r = 0; r < 4; ++r) per_split[kSplitNames[s]][kRoleNames[r]] = json::array();
  }
  for (uint64_t e = 0; e < store.num_episodes(); ++e) {
    const store::EpisodeRecord& ep = store.episode(e);
    if (ep.dataset != d) continue;
    json& list = per_split[kSplitNames[splits.split[e]]][kRoleNames[splits.role[e]]];
    if (lerobot) {
      const json meta = json::parse(store.episode_metadata(e), nullptr, false);
      if (!meta.is_object() || !meta.contains("episode_index") || !meta["episode_index"].is_number_integer()) {
        Fail("{}: episode {} of LeRobot dataset {} has no episode_index in its metadata", store.dir().string(), e,
             spec.name);
      }
      list.push_back(meta["episode_index"]);
    } else {
      const fs::path file(store.str(ep.source_file));
      const fs::path rel = file.lexically_relative(spec.source_path);
      const bool inside = !rel.empty() && *rel.begin() != "..";
      list.push_back({inside ? rel.string() : file.string(), ep.source_record});
    }
  }
  return {{"dataset", spec.name},
          {"format", spec.source_format},
          {"version", spec.source_version},
          {"root", spec.source_path},
          {"key", lerobot ? json("episode_index") : json({"shard", "record"})},
          {"splits", per_split}};
}

}  // namespace

void WriteSplits(const store::Store& store, const Request& request, const Splits& splits, const fs::path& dir) {
  AtomicDir out(dir);
  OutputFiles files(out.path());
  json counts = json::object();
  std::array<uint64_t, 4> all_roles{};
  for (int s = 0; s < 3; ++s) {
    uint64_t total = 0;
    for (int r = 0; r < 4; ++r) {
      const auto ids = splits.Ids(Split(s), Role(r));
      files.WriteIds(fmt::format("ids/{}/{}", kSplitNames[s], kRoleNames[r]), ids);
      counts[kSplitNames[s]][kRoleNames[r]] = ids.size();
      total += ids.size();
      all_roles[r] += ids.size();
    }
    counts[kSplitNames[s]]["total"] = total;
  }
  for (int r = 0; r < 4; ++r) counts["all"][kRoleNames[r]] = all_roles[r];
  counts["all"]["total"] = store.num_episodes();

  json members = json::array();
  json per_channel = json::object();
  for (const auto& c : request.boundary_options.channels) per_channel[c] = 0;
  for (const auto& m : splits.boundary.members) {
    members.push_back(MemberJson(m, splits.split[m.episode]));
    per_channel[m.channel] = per_channel.value(m.channel, 0) + 1;
  }
  const json thresholds = index::ThresholdsJson(splits.boundary);
  files.Write("boundary.json",
              "{\"thresholds\": " + thresholds.dump() + ",\n\"members\": " + LinePerElement(members) + "}\n");

  json pairs = json::array();
  std::array<std::vector<int64_t>, 3> pair_ids;
  uint64_t same_instruction = 0;
  for (const auto& sp : splits.mismatch) {
    const auto& p = sp.pair;
    json pair = index::ToJson(p);
    pair["split"] = kSplitNames[sp.split];
    pairs.push_back(std::move(pair));
    pair_ids[sp.split].push_back(static_cast<int64_t>(p.forget));
    pair_ids[sp.split].push_back(static_cast<int64_t>(p.retain));
    same_instruction += p.reason.starts_with("same instruction");
  }
  files.Write("mismatch.json", LinePerElement(pairs));
  for (int s = 0; s < 3; ++s) {
    files.Write(fmt::format("ids/{}/mismatch.npy", kSplitNames[s]), NpyInt64(pair_ids[s], {pair_ids[s].size() / 2, 2}));
  }

  json sources = json::array();
  for (uint32_t d = 0; d < store.manifest().datasets.size(); ++d) {
    std::string name = store.manifest().datasets[d].spec.name;
    for (char& c : name) {
      if (c == '/') c = '_';
    }
    const std::string file = "sources/" + name + ".json";
    files.Write(file, SourceIds(store, splits, d).dump() + "\n");
    sources.push_back({{"dataset", store.manifest().datasets[d].spec.name}, {"file", file}});
  }

  if (splits.refinement) files.Write("refinement.json", ToJson(*splits.refinement).dump(1) + "\n");

  json strata = json::array();
  for (const auto& st : splits.strata) {
    strata.push_back({{"split", kSplitNames[st.split]},
                      {"key", st.key},
                      {"episodes", st.episodes},
                      {"selected", st.selected},
                      {"forget", st.forget}});
  }
  json leaks = json::array();
  for (const auto& d : splits.leaks) leaks.push_back(index::ToJson(d));

  json top = {
      {"format", "vlaf-splits"},
      {"version", 1},
      {"store",
       {{"dir", fs::weakly_canonical(store.dir()).string()},
        {"content_hash", HexDigest(store.manifest().content_hash)},
        {"episodes", store.num_episodes()}}},
      {"request", request.ToJson()},
      {"seed", request.seed},
      {"counts", counts},
      {"selected", splits.selected.size()},
      {"seeds", splits.seeds},
      {"strata", strata},
      {"boundary", {{"thresholds", thresholds}, {"members", members.size()}, {"per_channel", per_channel}}},
      {"mismatch", {{"pairs", pairs.size()}, {"same_instruction", same_instruction}}},
      {"leaks", leaks},
      {"dedup", splits.dedup},
      {"sources", sources},
      {"warnings", splits.warnings},
      {"files", files.listing()},
  };
  if (splits.refinement) top["refinement"] = "refinement.json";
  if (!splits.held.empty()) top["held"] = splits.held;
  if (!splits.partition_from.empty()) top["partition_from"] = splits.partition_from;
  FileWriter w(out.path() / "splits.json");
  w.Append(top.dump(2) + "\n");
  w.Close();
  out.Commit();
}

}  // namespace vlaf::splits
