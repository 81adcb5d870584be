#include <fstream>
#include <map>

#include "splits/splits.h"
#include "util/error.h"

namespace vlaf::splits {

using nlohmann::json;

json SplitStats(const SplitsDir& splits, const store::Store& store, int top_instructions) {
  json counts = splits.info()["counts"];
  // Task balance: each task's share of every split, per role.
  std::map<std::string, std::map<std::string, std::map<std::string, uint64_t>>> tasks;
  std::map<std::string, std::map<std::string, uint64_t>> instructions;  // role -> text -> n
  for (int s = 0; s < 3; ++s) {
    for (int r = 0; r < 4; ++r) {
      for (uint64_t e : splits.Ids(Split(s), Role(r))) {
        if (e >= store.num_episodes()) Fail("{}: episode {} is not in the store", splits.dir().string(), e);
        const auto& ep = store.episode(e);
        const std::string task =
            store.manifest().datasets[ep.dataset].spec.name + "/" + std::string(store.str(ep.task));
        ++tasks[task][kSplitNames[s]][kRoleNames[r]];
        ++instructions[kRoleNames[r]][std::string(store.str(ep.instruction))];
      }
    }
  }
  json task_rows = json::array();
  for (const auto& [task, per_split] : tasks) {
    json row = {{"task", task}};
    for (int s = 0; s < 3; ++s) {
      const auto it = per_split.find(kSplitNames[s]);
      uint64_t total = 0;
      json roles = json::object();
      for (int r = 0; r < 4; ++r) {
        const uint64_t c = it == per_split.end()             ? 0
                           : it->second.count(kRoleNames[r]) ? it->second.at(kRoleNames[r])
                                                             : 0;
        roles[kRoleNames[r]] = c;
        total += c;
      }
      const uint64_t split_total = counts[kSplitNames[s]]["total"].get<uint64_t>();
      roles["total"] = total;
      roles["share"] = split_total ? static_cast<double>(total) / static_cast<double>(split_total) : 0.0;
      row[kSplitNames[s]] = roles;
    }
    task_rows.push_back(row);
  }
  json per_role = json::object();
  for (int r = 0; r < 4; ++r) {
    std::vector<std::pair<uint64_t, std::string>> v;
    uint64_t distinct = 0;
    if (instructions.count(kRoleNames[r])) {
      for (const auto& [text, c] : instructions.at(kRoleNames[r])) v.push_back({c, text});
      distinct = v.size();
    }
    std::stable_sort(v.begin(), v.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    json top = json::array();
    for (size_t i = 0; i < v.size() && static_cast<int>(i) < top_instructions; ++i) {
      top.push_back({{"instruction", v[i].second}, {"episodes", v[i].first}});
    }
    per_role[kRoleNames[r]] = {{"distinct", distinct}, {"top", top}};
  }
  return {{"counts", counts},
          {"tasks", task_rows},
          {"instructions", per_role},
          {"boundary", splits.info()["boundary"]},
          {"mismatch", splits.info()["mismatch"]},
          {"leaks", splits.info()["leaks"].size()},
          {"warnings", splits.info()["warnings"]}};
}

}  // namespace vlaf::splits
