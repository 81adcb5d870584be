add_library(vlaf_ingest STATIC
  crc32c.cc dataset_config.cc rlds_ingest.cc tfds_features.cc tfrecord_reader.cc example.proto)
protobuf_generate(TARGET vlaf_ingest IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_BINARY_DIR}/ingest)
target_include_directories(vlaf_ingest PUBLIC ${CMAKE_BINARY_DIR})
target_compile_definitions(vlaf_ingest PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_link_libraries(vlaf_ingest PUBLIC vlaf_store
  PRIVATE protobuf::libprotobuf yaml-cpp ZLIB::ZLIB spdlog::spdlog)
