#include <fstream>
#include <sstream>

#include "splits/splits.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/json_field.h"

namespace vlaf::splits {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::vector<uint64_t> ReadIds(const fs::path& file) {
  std::ifstream in(file);
  if (!in) Fail("{}: cannot open", file.string());
  const json j = json::parse(in, nullptr, false);
  if (!j.is_array()) Fail("{}: expected a JSON array of episode ids", file.string());
  try {
    return j.get<std::vector<uint64_t>>();
  } catch (const json::exception&) {
    Fail("{}: expected a JSON array of episode ids", file.string());
  }
}

}  // namespace

SplitsDir SplitsDir::Open(const fs::path& dir) {
  const fs::path file = dir / "splits.json";
  std::ifstream in(file);
  if (!in) Fail("{}: cannot open (not a splits directory?)", file.string());
  SplitsDir s;
  s.dir_ = dir;
  s.info_ = json::parse(in, nullptr, false);
  if (!s.info_.is_object() || s.info_.value("format", "") != "vlaf-splits") {
    Fail("{}: not a vlaf splits file", file.string());
  }
  if (JsonField<int>(s.info_, "version", file.string()) != 1) {
    Fail("{}: splits version {} is not supported", file.string(), s.info_["version"].dump());
  }
  for (const json& f : JsonField<json>(s.info_, "files", file.string())) {
    const std::string name = JsonField<std::string>(f, "name", file.string());
    const fs::path p = dir / name;
    if (!fs::exists(p)) Fail("{}: {} is missing", dir.string(), name);
    if (HexDigest(HashFile(p)) != JsonField<std::string>(f, "xxh64", file.string())) {
      Fail("{}: {} does not match its hash in splits.json (changed or damaged)", dir.string(), name);
    }
  }
  for (int sp = 0; sp < 3; ++sp) {
    for (int r = 0; r < 4; ++r) {
      s.ids_[sp][r] = ReadIds(dir / "ids" / kSplitNames[sp] / (std::string(kRoleNames[r]) + ".json"));
    }
  }
  return s;
}

std::string SplitsDir::held() const {
  return info_.contains("held") ? JsonField<std::string>(info_, "held", (dir_ / "splits.json").string()) : "";
}

std::string SplitsDir::request_name() const {
  const std::string origin = (dir_ / "splits.json").string();
  return JsonField<std::string>(JsonField<nlohmann::json>(info_, "request", origin), "name", origin + ": request");
}

std::optional<ContactRule> SplitsDir::contact_rule() const {
  const std::string origin = (dir_ / "splits.json").string() + ": request.select";
  const nlohmann::json& request = JsonField<nlohmann::json>(info_, "request", origin);
  return request.contains("select") ? RequiredContactRule(request["select"], origin) : std::nullopt;
}

size_t SplitsDir::Count(Split s, Role r) const {
  const std::string origin = (dir_ / "splits.json").string() + ": counts";
  const nlohmann::json split =
      JsonField<nlohmann::json>(JsonField<nlohmann::json>(info_, "counts", origin), kSplitNames[s], origin);
  return JsonField<size_t>(split, kRoleNames[r], origin + ": " + kSplitNames[s]);
}

void SplitsDir::CheckStore(const store::Store& store) const {
  const std::string want = JsonField<std::string>(JsonField<json>(info_, "store", (dir_ / "splits.json").string()),
                                                  "content_hash", dir_.string());
  if (HexDigest(store.manifest().content_hash) != want) {
    Fail("{}: the splits were made from a store with content hash {}, but {} has {}", dir_.string(), want,
         store.dir().string(), HexDigest(store.manifest().content_hash));
  }
}

std::vector<Split> SplitsDir::Partition(const store::Store& store) const {
  CheckStore(store);
  const uint64_t num_episodes = store.num_episodes();
  std::vector<int> split(num_episodes, -1);
  for (int s = 0; s < 3; ++s) {
    for (int r = 0; r < 4; ++r) {
      for (uint64_t e : ids_[s][r]) {
        if (e >= num_episodes || split[e] >= 0) {
          Fail("{}: episode {} is {} (not a partition of a store of {} episodes)", dir_.string(), e,
               e >= num_episodes ? "out of range" : "listed twice", num_episodes);
        }
        split[e] = s;
      }
    }
  }
  std::vector<Split> out(num_episodes);
  for (uint64_t e = 0; e < num_episodes; ++e) {
    if (split[e] < 0) Fail("{}: episode {} is in no split (not made from this store)", dir_.string(), e);
    out[e] = Split(split[e]);
  }
  return out;
}

std::unique_ptr<store::Store> SplitsDir::OpenStore(const fs::path& store_dir) const {
  const json& st = JsonField<json>(info_, "store", (dir_ / "splits.json").string());
  const fs::path path = store_dir.empty() ? fs::path(JsonField<std::string>(st, "dir", dir_.string())) : store_dir;
  auto store = store::Store::Open(path);
  CheckStore(*store);
  return store;
}

}  // namespace vlaf::splits
