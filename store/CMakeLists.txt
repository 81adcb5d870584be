add_library(vlaf_store STATIC
  manifest.cc stats.cc store_reader.cc store_writer.cc verify.cc)
target_link_libraries(vlaf_store PUBLIC vlaf_util nlohmann_json::nlohmann_json)
