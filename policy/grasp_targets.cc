#include "policy/grasp_targets.h"

#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include "sim/evaluate.h"
#include "sim/scene.h"

namespace vlaf::policy {

std::map<uint64_t, GraspTarget> GraspTargets(const store::Store& store, const std::vector<uint64_t>& episodes) {
  std::map<uint64_t, GraspTarget> out;
  for (uint64_t e : episodes) {
    const nlohmann::json meta = nlohmann::json::parse(store.episode_metadata(e), nullptr, false);
    if (!meta.is_object() || !meta.contains("scene")) continue;
    const sim::TabletopMeta m =
        sim::TabletopMeta::FromJson(meta, fmt::format("{}: episode {}", store.dir().string(), e));
    const sim::SceneObject& o = m.scene.objects.at(static_cast<size_t>(m.grasped));
    out[e] = {static_cast<float>(o.x / sim::kTableHalf), static_cast<float>(o.y / sim::kTableHalf)};
  }
  return out;
}

}  // namespace vlaf::policy
