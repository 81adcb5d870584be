#include "unlearn/forget_frames.h"

#include <spdlog/spdlog.h>

#include <map>

#include "util/error.h"

namespace vlaf::unlearn {

std::vector<policy::FrameExample> ForgetFrames(const splits::SplitsDir& sdir, const store::Store& store,
                                               const std::set<uint32_t>& datasets, const UnlearnConfig& c) {
  std::vector<policy::FrameExample> all =
      policy::EpisodeFrames(store, sdir.Ids(splits::kTrain, splits::kForget), datasets);
  if (c.forget_frames == ForgetFrameChoice::kAll) return all;
  const std::optional<splits::ContactRule> rule = sdir.contact_rule();
  if (!rule) {
    Fail("{}: forget_frames: approach needs a request whose selection requires a contact rule (docs/splits.md)",
         sdir.dir().string());
  }
  // The last frame kept per episode: its first contact (an episode whose object never moves
  // keeps none; the rule selected it some other way).
  std::map<uint64_t, uint64_t> last;
  for (uint64_t e : sdir.Ids(splits::kTrain, splits::kForget)) {
    if (!datasets.count(store.episode(e).dataset)) continue;
    const std::optional<size_t> t = rule->FirstContactFrame(rule->Poses(store, e));
    if (t) last[e] = store.episode(e).first_frame + *t;
  }
  std::vector<policy::FrameExample> approach;
  for (const policy::FrameExample& f : all) {
    const auto it = last.find(f.episode);
    if (it != last.end() && f.frame <= it->second) approach.push_back(f);
  }
  if (approach.empty()) Fail("{}: forget_frames: approach leaves no forget frame", sdir.dir().string());
  spdlog::info("unlearn: D_f is the approach of {} forget episodes: {} of their {} frames", last.size(),
               approach.size(), all.size());
  return approach;
}

}  // namespace vlaf::unlearn
