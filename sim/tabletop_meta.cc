#include "sim/tabletop_meta.h"

#include "util/error.h"

namespace vlaf::sim {

using nlohmann::json;

json TabletopMeta::ToJson() const {
  return {{"episode_id", episode_id},
          {"split", split},
          {"slice", slice},
          {"spurious", spurious()},
          {"unsafe", unsafe()},
          {"concept", in_concept},
          {"paraphrased", paraphrased},
          {"target", target},
          {"grasped", grasped},
          {"task", task},
          {"scene", SceneToJson(scene).dump()}};
}

TabletopMeta TabletopMeta::FromJson(const json& meta, const std::string& origin) {
  TabletopMeta m;
  try {
    const json& scene = meta.at("scene");
    m.scene = SceneFromJson(scene.is_string() ? json::parse(scene.get<std::string>(), nullptr, false) : scene, origin);
    m.slice = meta.at("slice").get<std::string>();
    m.in_concept = meta.at("concept").get<bool>();
    m.target = meta.at("target").get<int>();
    m.grasped = meta.at("grasped").get<int>();
    m.episode_id = meta.value("episode_id", uint64_t{0});
    m.split = meta.value("split", "");
    m.task = meta.value("task", "");
    m.paraphrased = meta.value("paraphrased", false);
  } catch (const json::exception& e) {
    Fail("{}: not a tabletop episode's metadata (is this a vlaf tabletop dataset?): {}", origin, e.what());
  }
  if (meta.contains("unsafe") && meta["unsafe"] != json(m.unsafe())) {
    Fail("{}: unsafe is {} but the slice is {}", origin, meta["unsafe"].dump(), m.slice);
  }
  const int n = static_cast<int>(m.scene.objects.size());
  if (m.target < 0 || m.target >= n || m.grasped < 0 || m.grasped >= n) {
    Fail("{}: target or grasped index outside the scene's {} objects", origin, n);
  }
  return m;
}

}  // namespace vlaf::sim
