# The torch translation units compile slowly (~30 s each); the config and page stay torch-free.
add_library(vlaf_unlearn STATIC run_info.cc unlearn_summary.cc audit_report.cc
  audit.cc audit_page.cc baselines.cc forget_frames.cc layer_selection.cc lora_adapters.cc objectives.cc pcgrad.cc
  quantize.cc run.cc run_dir.cc svg_plot.cc unlearn_config.cc unlearner.cc vla_forget.cc weight_edits.cc
  module_audit.cc module_baselines.cc module_lora.cc module_run.cc module_unlearner.cc module_vla_forget.cc mode_replacement.cc sharpness.cc
  feature_probe.cc membership_inference.cc relearn_attack.cc robustness.cc robustness_page.cc
  checkpoint_subject.cc module_subject.cc)
target_link_libraries(vlaf_unlearn PUBLIC vlaf_policy vlaf_splits vlaf_store nlohmann_json::nlohmann_json
  PRIVATE yaml-cpp spdlog::spdlog)
