# Parquet footer and page headers: C++ generated from the project's parquet.thrift.
set(PARQUET_GEN ${CMAKE_BINARY_DIR}/ingest/parquet_types.cpp ${CMAKE_BINARY_DIR}/ingest/parquet_types.h)
add_custom_command(OUTPUT ${PARQUET_GEN}
  COMMAND thrift --gen cpp:no_skeleton -out ${CMAKE_BINARY_DIR}/ingest ${CMAKE_CURRENT_SOURCE_DIR}/parquet.thrift
  DEPENDS parquet.thrift)

add_library(vlaf_ingest STATIC
  crc32c.cc dataset_config.cc decoded_batch.cc image_codec.cc lerobot_dataset.cc lerobot_ingest.cc ingest_sources.cc parquet_delta.cc parquet_reader.cc parquet_rle.cc path_template.cc rlds_ingest.cc
  tfds_dir.cc tfds_features.cc tfrecord_reader.cc tfrecord_writer.cc video_reader.cc zarr_array.cc zarr_ingest.cc example.proto ${PARQUET_GEN})
protobuf_generate(TARGET vlaf_ingest IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_BINARY_DIR}/ingest)
target_include_directories(vlaf_ingest PUBLIC ${CMAKE_BINARY_DIR})
target_compile_definitions(vlaf_ingest PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_link_libraries(vlaf_ingest PUBLIC vlaf_store
  PRIVATE protobuf::libprotobuf yaml-cpp ZLIB::ZLIB spdlog::spdlog PkgConfig::THRIFT
  Snappy::snappy zstd::libzstd_shared PkgConfig::TURBOJPEG PkgConfig::BLOSC ${OpenCV_LIBS})
