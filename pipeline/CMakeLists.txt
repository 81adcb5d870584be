add_library(vlaf_pipeline STATIC pipeline_config.cc run_pipeline.cc run_report.cc stage_record.cc)
target_link_libraries(vlaf_pipeline PUBLIC nlohmann_json::nlohmann_json
  PRIVATE vlaf_unlearn vlaf_triage vlaf_policy vlaf_splits vlaf_index vlaf_sim vlaf_ingest vlaf_store yaml-cpp spdlog::spdlog)
