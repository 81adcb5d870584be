find_package(Eigen3 3.3 REQUIRED NO_MODULE)
add_library(vlaf_triage STATIC checkpoint_triage_policy.cc module_triage_policy.cc gradient_features.cc influence_scores.cc swap_divergence.cc swap_proposal.cc word_swaps.cc reseed.cc rollout_seeds.cc rollout_selection.cc triage.cc triage_report.cc triage_options.cc join_rule.cc guard.cc scoring_method.cc gradient_method.cc embedding_method.cc counterfactual_method.cc curation.cc)
target_link_libraries(vlaf_triage PUBLIC vlaf_policy vlaf_splits vlaf_index vlaf_store
  PRIVATE Eigen3::Eigen spdlog::spdlog nlohmann_json::nlohmann_json)
