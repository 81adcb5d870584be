#include "index/result_json.h"

#include <fstream>
#include <set>

#include "util/error.h"

namespace vlaf::index {

using nlohmann::json;

json ToJson(const BoundaryMember& m) {
  return {{"episode", m.episode}, {"partner", m.partner},         {"channel", m.channel},
          {"visual", m.visual},   {"instruction", m.instruction}, {"trajectory", m.trajectory}};
}

json ThresholdsJson(const BoundarySet& b) {
  return {{"visual_min", b.visual_min}, {"instruction_min", b.instruction_min}, {"trajectory_max", b.trajectory_max}};
}

json ToJson(const MismatchPair& p) {
  return {{"forget", p.forget}, {"retain", p.retain},         {"instruction", p.instruction},
          {"visual", p.visual}, {"trajectory", p.trajectory}, {"combined", p.combined},
          {"reason", p.reason}};
}

json ToJson(const Duplicate& d) { return {{"forget", d.forget}, {"copy", d.copy}, {"why", d.why}}; }

std::vector<uint64_t> ReadEpisodeIdFile(const std::filesystem::path& file, const store::Store& store) {
  std::ifstream in(file);
  if (!in) Fail("{}: cannot open", file.string());
  const json j = json::parse(in, nullptr, false);
  if (!j.is_array()) Fail("{}: expected a JSON array of episode ids", file.string());
  std::set<uint64_t> ids;
  for (const auto& v : j) {
    if (!v.is_number_unsigned() || v.get<uint64_t>() >= store.num_episodes()) {
      Fail("{}: {} is not an episode id of {} (0..{})", file.string(), v.dump(), store.dir().string(),
           store.num_episodes() - 1);
    }
    ids.insert(v.get<uint64_t>());
  }
  return {ids.begin(), ids.end()};
}

}  // namespace vlaf::index
