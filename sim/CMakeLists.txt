find_package(fcl REQUIRED)
add_library(vlaf_sim STATIC
  evaluate.cc image_strip.cc instructions.cc metrics.cc numpy_random.cc policies.cc pusht.cc pusht_checks.cc pusht_eval.cc pusht_render.cc rollout.cc rollout_recorder.cc scene.cc
  simulator.cc tabletop.cc tabletop_meta.cc)
target_link_libraries(vlaf_sim PUBLIC vlaf_ingest nlohmann_json::nlohmann_json ${OpenCV_LIBS}
  PRIVATE fcl yaml-cpp protobuf::libprotobuf chipmunk)
