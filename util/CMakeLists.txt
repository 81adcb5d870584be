add_library(vlaf_util STATIC
  atomic_dir.cc base64.cc config_dir.cc file_writer.cc hash.cc mapped_file.cc mpi_world.cc npy.cc malloc_tuning.cc progress.cc rank_statistics.cc text_format.cc
  utf8.cc)
target_link_libraries(vlaf_util PUBLIC fmt::fmt PkgConfig::XXHASH PRIVATE MPI::MPI_CXX)
target_compile_definitions(vlaf_util PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
