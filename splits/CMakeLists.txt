add_library(vlaf_splits STATIC
  make_splits.cc report.cc report_page.cc request.cc selector.cc contact_rule.cc split_stats.cc splits_dir.cc
  splits_writer.cc refinement.cc)
target_link_libraries(vlaf_splits PUBLIC vlaf_index vlaf_store nlohmann_json::nlohmann_json
  PRIVATE yaml-cpp ${OpenCV_LIBS})
