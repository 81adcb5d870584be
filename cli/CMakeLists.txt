add_executable(vlaf main.cc index_cmd.cc ingest_cmd.cc policy_cmd.cc sim_cmd.cc splits_cmd.cc store_cmd.cc triage_cmd.cc unlearn_cmd.cc audit_cmd.cc run_cmd.cc)
target_link_libraries(vlaf PRIVATE vlaf_pipeline vlaf_unlearn vlaf_triage vlaf_policy vlaf_splits vlaf_index vlaf_sim vlaf_ingest vlaf_store CLI11::CLI11 spdlog::spdlog)
set_target_properties(vlaf PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
