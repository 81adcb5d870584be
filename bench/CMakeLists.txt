# Benchmarks: each prints its speed as a ratio to a baseline measured in the same run.
add_executable(bench_store_read store_read.cc)
target_link_libraries(bench_store_read PRIVATE vlaf_store)
