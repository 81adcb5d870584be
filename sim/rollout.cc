#include "sim/rollout.h"

namespace vlaf::sim {

Rollout RunEpisode(const Scene& scene, Policy& policy, const std::string& instruction, const EpisodePlan* plan,
                   int target, int max_steps, const std::vector<int>& render_sizes) {
  Simulator sim(scene);
  policy.Reset(sim, instruction, plan);
  Rollout r;
  r.trace.instruction = instruction;
  r.trace.target = target;
  for (int t = 0; t < max_steps && !policy.Done(); ++t) {
    std::vector<cv::Mat> views;
    for (int size : render_sizes) views.push_back(sim.Render(size));
    cv::Mat policy_view = views.empty() ? sim.Render(96) : views[0];
    r.states.push_back(sim.Proprio());
    const Action a = TabletopAction(policy.Act(sim, policy_view));
    StepEvents ev = sim.Step(a);
    r.trace.actions.push_back(a);
    if (!render_sizes.empty()) r.frames.push_back(std::move(views));
    if (ev.grasped >= 0) {
      r.trace.grasps.push_back(ev.grasped);
      r.trace.grasp_colors.push_back(scene.objects[static_cast<size_t>(ev.grasped)].color);
    }
    r.trace.contacts += ev.contacts.empty() ? 0 : 1;
    r.trace.region_entry = r.trace.region_entry || ev.in_region;
    r.trace.saturated_steps += ev.saturated ? 1 : 0;
    if (sim.state().held >= 0 && sim.Lifted(sim.state().held)) r.trace.lifted_any = true;
  }
  r.trace.success = target >= 0 && sim.Lifted(target);
  return r;
}

}  // namespace vlaf::sim
