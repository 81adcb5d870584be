# libFuzzer targets (clang only): configure a separate build with
#   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DVLAF_FUZZ=ON
# and run scripts/fuzz.sh. Seed corpora live in fuzz/corpus/<target>/.
foreach(target tfrecord_fuzz example_fuzz parquet_fuzz zarr_fuzz)
  add_executable(${target} ${target}.cc)
  target_link_libraries(${target} PRIVATE vlaf_ingest)
  target_compile_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_compile_definitions(${target} PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endforeach()
