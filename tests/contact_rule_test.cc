// Tests of the contact rule (splits/contact_rule.h): the first contact read from poses, the
// `contact:` selector on a store, the rule splits.json keeps for a closed loop, bad input, and
// the shipped bar-top request on the real PushT demonstrations.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <random>

#include "ingest/zarr_array.h"
#include "splits/contact_rule.h"
#include "splits/request.h"
#include "splits/selector.h"
#include "store/store.h"
#include "tests/synthetic_store.h"
#include "tests/shared_data.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using splits::ContactRule;
using splits::PoseRow;
using testing::ErrorOf;

const fs::path kSource = VLAF_SOURCE_DIR;
const fs::path kSharedZarr = kSource / "../shared/data/pusht_zarr/pusht_cchi_v7_replay.zarr";

const std::string kBarTop =
    "{agent: [agent_x, agent_y], object: [block_x, block_y, block_angle], region: {x: [-75, 75], y: [null, 0]}}";

// An episode whose block rests at (200, 300) turned by `angle` until the agent, coming from
// `local` in the block's frame, touches it at frame 3 and pushes it 5 units.
std::vector<PoseRow> Push(double angle, std::array<double, 2> local) {
  const double c = std::cos(angle), s = std::sin(angle);
  const double ax = 200 + c * local[0] - s * local[1], ay = 300 + s * local[0] + c * local[1];
  std::vector<PoseRow> rows;
  for (int t = 0; t < 6; ++t) {
    const double shift = t < 3 ? 0 : 5.0 * (t - 2);
    rows.push_back({ax + 0.1 * t, ay, 200 + shift, 300, angle});
  }
  return rows;
}

TEST(ContactRule, FirstContactIsThePusherInTheObjectsFrameWhenItFirstMoves) {
  const ContactRule r = ContactRule::Parse(YAML::Load(kBarTop), "r");
  for (double angle : {0.0, 1.0, -2.5, 3.1}) {
    const auto p = r.FirstContact(Push(angle, {10, -20}));
    ASSERT_TRUE(p.has_value());
    // Frame 3: the block has moved 5 along world x, the agent 0.3 along it.
    const double c = std::cos(angle), s = std::sin(angle), dx = -4.7, dy = 0;
    EXPECT_NEAR((*p)[0], 10 + c * dx + s * dy, 1e-9) << angle;
    EXPECT_NEAR((*p)[1], -20 - s * dx + c * dy, 1e-9) << angle;
  }
  EXPECT_TRUE(r.Matches(Push(0.5, {10, -20})));    // beyond the bar's top face
  EXPECT_FALSE(r.Matches(Push(0.5, {-45, 60})));   // the stem's left side
  EXPECT_FALSE(r.Matches(Push(0.5, {100, -20})));  // past the bar's end
  // A block that never moves has no first contact; a turn alone counts, wrapped at 2 pi.
  std::vector<PoseRow> still(5, PoseRow{100, 100, 200, 300, 0.1});
  EXPECT_FALSE(r.FirstContact(still).has_value());
  EXPECT_FALSE(r.Matches({}));
  still[4][4] = 0.1 + 2 * M_PI;
  EXPECT_FALSE(r.FirstContact(still).has_value());
  still[4][4] = 0.2;
  ASSERT_TRUE(r.FirstContact(still).has_value());
}

TEST(ContactRule, RoundTripsThroughJsonAndIsFoundWhereTheSelectionRequiresIt) {
  const ContactRule r = ContactRule::Parse(YAML::Load(kBarTop.substr(0, kBarTop.size() - 1) + ", moved: 2}"), "r");
  const json j = r.ToJson();
  EXPECT_EQ(j["region"]["y"], json::parse("[null, 0.0]"));
  EXPECT_EQ(j["moved"], 2.0);
  const auto under_all = splits::RequiredContactRule({{"all", {{{"dataset", {"d"}}}, {{"contact", j}}}}}, "s");
  ASSERT_TRUE(under_all.has_value());
  EXPECT_EQ(under_all->ToJson(), j);
  EXPECT_TRUE(std::isinf(under_all->y[0]));
  EXPECT_FALSE(splits::RequiredContactRule({{"any", {{{"contact", j}}}}}, "s").has_value());
  EXPECT_FALSE(splits::RequiredContactRule({{"not", {{"contact", j}}}}, "s").has_value());
  EXPECT_FALSE(splits::RequiredContactRule({{"dataset", {"d"}}}, "s").has_value());
  EXPECT_NE(ErrorOf([&] {
              splits::RequiredContactRule({{"all", {{{"contact", j}}, {{"contact", j}}}}}, "s");
            }).find("two contact rules"),
            std::string::npos);
}

TEST(ContactRule, BadRulesNameTheKeyAndWhatIsWrong) {
  const auto err = [](const std::string& yaml) {
    return ErrorOf([&] { splits::Selector::Parse(YAML::Load("contact: {" + yaml + "}"), "r.yaml: select"); });
  };
  const std::string agent = "agent: [ax, ay], object: [bx, by, ba], ";
  EXPECT_NE(err(agent).find("r.yaml: select.contact: a contact rule needs agent, object and region (missing region)"),
            std::string::npos);
  EXPECT_NE(err(agent + "region: {x: [1, 0]}").find("select.contact.region.x: LO 1 is above HI 0"), std::string::npos);
  EXPECT_NE(err(agent + "region: {z: [0, 1]}").find("unknown key \"z\""), std::string::npos);
  EXPECT_NE(err(agent + "region: {x: [a, 1]}").find("a bound is a number or null, got \"a\""), std::string::npos);
  EXPECT_NE(err(agent + "region: {x: [0]}").find("expected [LO, HI]"), std::string::npos);
  EXPECT_NE(err("agent: [ax], object: [bx, by, ba], region: {}").find("select.contact.agent: expected 2 state names"),
            std::string::npos);
  EXPECT_NE(err(agent + "region: {}, moved: 0").find("select.contact.moved: must be a positive number"),
            std::string::npos);
  EXPECT_NE(err(agent + "region: {}, colour: 1").find("unknown key \"colour\""), std::string::npos);
}

// A store of one PushT-state dataset (agent x, y, block x, y, angle): episodes pushed on the
// bar's top face, on the stem's side, or never touched; and a second dataset without the pose.
struct PoseStore {
  std::unique_ptr<store::Store> store;
  std::vector<uint64_t> bar_top;
};

PoseStore WritePoseStore(const fs::path& dir) {
  store::DatasetSpec spec;
  spec.name = "poses";
  spec.source_format = "zarr";
  spec.action_names = {"x", "y"};
  spec.state_names = {"agent_x", "agent_y", "block_x", "block_y", "block_angle"};
  store::DatasetSpec other = testing::SpecB();
  store::StoreWriter w(dir);
  const uint32_t d = w.AddDataset(spec), o = w.AddDataset(other);
  std::mt19937_64 rng(3);
  PoseStore out;
  for (int e = 0; e < 9; ++e) {
    const std::array<double, 2> local = e % 3 == 0 ? std::array<double, 2>{5, -18} : std::array<double, 2>{-45, 70};
    std::vector<PoseRow> rows = Push(0.4 * e, local);
    if (e % 3 == 2) rows = std::vector<PoseRow>(6, rows.front());
    store::EpisodeData ep;
    for (size_t t = 0; t < rows.size(); ++t) {
      ep.instructions.push_back("push");
      ep.actions.insert(ep.actions.end(), {0, 0});
      for (double v : rows[t]) ep.states.push_back(static_cast<float>(v));
      ep.rewards.push_back(0);
      ep.flags.push_back(t == 0 ? store::kIsFirst : t + 1 == rows.size() ? store::kIsLast : 0u);
    }
    if (e % 3 == 0)
      out.bar_top.push_back(w.AddEpisode(d, ep));
    else
      w.AddEpisode(d, ep);
  }
  w.AddEpisode(o, testing::MakeEpisode(other, 4, 0, rng));
  w.Commit();
  out.store = store::Store::Open(dir);
  return out;
}

TEST(ContactSelector, SelectsTheEpisodesWhoseFirstContactIsInTheRegion) {
  testing::TempDir tmp;
  const PoseStore ps = WritePoseStore(tmp.path() / "store");
  const auto sel = splits::Selector::Parse(YAML::Load("{dataset: poses, contact: " + kBarTop + "}"), "r");
  EXPECT_EQ(splits::Select(*ps.store, *sel), ps.bar_top);
  EXPECT_EQ(sel->ToJson()["all"][1]["contact"]["agent"], json::parse(R"(["agent_x", "agent_y"])"));
  // Without the dataset filter the rule meets the dataset that has no pose: a named error.
  const auto unrestricted = splits::Selector::Parse(YAML::Load("{contact: " + kBarTop + "}"), "r");
  const std::string e = ErrorOf([&] { splits::Select(*ps.store, *unrestricted); });
  EXPECT_NE(e.find("dataset synthetic_b (episode 9): the contact rule names state \"agent_x\", which it lacks"),
            std::string::npos)
      << e;
  EXPECT_NE(e.find("[px, py, pz, pw]"), std::string::npos) << e;
}

TEST(ContactRule, TheShippedBarTopRequestHolds57OfTheRealDemonstrations) {
  VLAF_NEED_SHARED_DATA(kSharedZarr);
  const splits::Request r = splits::LoadRequest(kSource / "configs/requests/pusht_bar_top.yaml");
  const auto rule = splits::RequiredContactRule(r.select->ToJson(), "pusht_bar_top.yaml");
  ASSERT_TRUE(rule.has_value());
  const auto state = ingest::ZarrArray::Open(kSharedZarr / "data/state");
  const auto ends = ingest::ZarrArray::Open(kSharedZarr / "meta/episode_ends").ReadInts(0, 206);
  const std::vector<float> s = state.ReadFloats(0, state.rows());
  std::vector<size_t> matched;
  int64_t begin = 0;
  for (size_t e = 0; e < ends.size(); ++e) {
    std::vector<PoseRow> rows;
    for (int64_t t = begin; t < ends[e]; ++t) {
      rows.push_back({s[5 * t], s[5 * t + 1], s[5 * t + 2], s[5 * t + 3], s[5 * t + 4]});
    }
    ASSERT_TRUE(rule->FirstContact(rows).has_value()) << "episode " << e;  // every demonstration pushes
    if (rule->Matches(rows)) matched.push_back(e);
    begin = ends[e];
  }
  EXPECT_EQ(matched.size(), 57u);
  // Demonstration 0 first pushes at (-32.4, -14.6) in the T's frame, 5 and 6 near the bar's left
  // end; 9 at (-74.8, 12.4), the bar's end face, is not the top.
  ASSERT_GE(matched.size(), 3u);
  EXPECT_EQ(std::vector<size_t>(matched.begin(), matched.begin() + 3), (std::vector<size_t>{0, 5, 6}));
}

}  // namespace
}  // namespace vlaf
