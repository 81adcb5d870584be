# Benchmarks: each prints its speed as a ratio to a baseline measured in the same run.
# A TorchScript policy's unlearning step in LibTorch against eager PyTorch (bench/module_step_reference.py).
add_library(vlaf_bench_module_step STATIC module_step.cc)
target_link_libraries(vlaf_bench_module_step PUBLIC vlaf_policy)
target_compile_definitions(vlaf_bench_module_step PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

add_executable(bench_store_read store_read.cc)
target_link_libraries(bench_store_read PRIVATE vlaf_store nlohmann_json::nlohmann_json)

add_executable(bench_ingest ingest_bench.cc)
target_link_libraries(bench_ingest PRIVATE vlaf_ingest nlohmann_json::nlohmann_json protobuf::libprotobuf)
target_compile_definitions(bench_ingest PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

add_executable(bench_index index_bench.cc)
target_link_libraries(bench_index PRIVATE vlaf_index nlohmann_json::nlohmann_json)

add_executable(bench_train train_bench.cc)
target_link_libraries(bench_train PRIVATE vlaf_policy)
target_compile_definitions(bench_train PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

add_executable(bench_triage triage_bench.cc)
target_link_libraries(bench_triage PRIVATE vlaf_triage vlaf_bench_module_step spdlog::spdlog)

add_executable(bench_module_step module_step_bench.cc)
target_link_libraries(bench_module_step PRIVATE vlaf_bench_module_step)

add_executable(bench_unlearn unlearn_bench.cc)
target_link_libraries(bench_unlearn PRIVATE vlaf_unlearn vlaf_bench_module_step spdlog::spdlog)
target_compile_definitions(bench_unlearn PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

find_package(PCL 1.13 REQUIRED COMPONENTS common kdtree)  # the baseline bench_chamfer compares against
add_executable(bench_chamfer chamfer_bench.cc)
target_include_directories(bench_chamfer PRIVATE ${PCL_INCLUDE_DIRS})
target_link_libraries(bench_chamfer PRIVATE vlaf_index ${PCL_LIBRARIES} nlohmann_json::nlohmann_json fmt::fmt)

# A generated store of any size for the scale measurements (bench/scale_pipeline.sh).
add_executable(make_scale_store make_scale_store.cc)
target_link_libraries(make_scale_store PRIVATE vlaf_store fmt::fmt ${OpenCV_LIBS})


add_executable(bench_rollout_triage rollout_triage_bench.cc)
target_link_libraries(bench_rollout_triage PRIVATE vlaf_triage spdlog::spdlog)
