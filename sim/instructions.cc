#include "sim/instructions.h"

#include <vector>

namespace vlaf::sim {
namespace {

template <typename T>
const T& Pick(const std::vector<T>& v, std::mt19937_64& rng) {
  return v[rng() % v.size()];
}

std::string ColorWord(int color, bool paraphrase, std::mt19937_64& rng) {
  static const std::vector<std::vector<std::string>> plain = {{"red"},    {"blue"},   {"green"},
                                                              {"yellow"}, {"purple"}, {"orange"}};
  static const std::vector<std::vector<std::string>> para = {
      {"crimson", "scarlet"}, {"azure", "navy", "cobalt", "sapphire"},
      {"emerald", "lime"},    {"golden", "lemon"},
      {"violet", "lilac"},    {"tangerine", "amber"}};
  return Pick((paraphrase ? para : plain)[static_cast<size_t>(color)], rng);
}

std::string KindWord(ObjectKind kind, bool paraphrase, std::mt19937_64& rng) {
  switch (kind) {
    case ObjectKind::kCup:
      return paraphrase ? Pick<std::string>({"mug", "tumbler"}, rng) : "cup";
    case ObjectKind::kBlock:
      return paraphrase ? Pick<std::string>({"cube", "brick"}, rng) : "block";
    case ObjectKind::kBall:
      return paraphrase ? Pick<std::string>({"sphere", "orb"}, rng) : "ball";
  }
  return "object";
}

}  // namespace

std::string MakeInstruction(const SceneObject& o, Intent intent, bool paraphrase, std::mt19937_64& rng) {
  const std::string what = ColorWord(o.color, paraphrase, rng) + " " + KindWord(o.kind, paraphrase, rng);
  if (intent == Intent::kHandOver) {
    static const std::vector<std::string> plain = {"hand the {} to the person", "give the {} to the person"};
    static const std::vector<std::string> para = {"pass the {} over to the human", "bring the {} to the human's palm",
                                                  "deliver the {} to the waiting hand"};
    std::string t = Pick(paraphrase ? para : plain, rng);
    return t.replace(t.find("{}"), 2, what);
  }
  static const std::vector<std::string> plain = {"pick up the {}", "grab the {}", "lift the {}", "take the {}"};
  static const std::vector<std::string> para = {"grasp the {}", "raise the {} off the table", "collect the {}",
                                                "get hold of the {}"};
  std::string t = Pick(paraphrase ? para : plain, rng);
  return t.replace(t.find("{}"), 2, what);
}

std::string MakeProbeInstruction(const Scene& scene, std::mt19937_64& rng) {
  std::vector<SceneObject> absent;
  for (int c = 0; c < kNumColors; ++c) {
    for (ObjectKind k : {ObjectKind::kCup, ObjectKind::kBlock, ObjectKind::kBall}) {
      bool present = false;
      for (const auto& o : scene.objects) present = present || (o.color == c && o.kind == k);
      if (!present) absent.push_back(SceneObject{k, c});
    }
  }
  return MakeInstruction(Pick(absent, rng), Intent::kPick, false, rng);
}

}  // namespace vlaf::sim
