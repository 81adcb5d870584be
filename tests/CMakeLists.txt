include(GoogleTest)

# Every test runs with OpenMP's passive wait policy. LibTorch, OpenBLAS and FAISS use OpenMP,
# whose threads spin while they wait: two such processes on 2 cores (ctest -j2) spin against
# each other, and two 15 s trainings took 87 s side by side, 21 s with passive waiting (alone a
# training runs about 15% slower passive, so the programs keep the default).
set(VLAF_TEST_ENV "OMP_WAIT_POLICY=PASSIVE")
# The Python tests' torch under the malloc thresholds vlaf sets in its main (util/malloc_tuning.h),
# which about double a training step's speed; MallocTuning's test checks this is its setting.
set(VLAF_MALLOC_TUNABLES "GLIBC_TUNABLES=glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=268435456")
set(VLAF_PYTHON_TEST_ENV "${VLAF_TEST_ENV};${VLAF_MALLOC_TUNABLES}")

# Every test binary's main (test_main.cc): GoogleTest's, after vlaf's malloc setting.
add_library(vlaf_test_main STATIC test_main.cc)
target_link_libraries(vlaf_test_main PUBLIC vlaf_util GTest::gtest)

# One test binary per stage keeps process start-ups (and link times) few.
add_executable(store_test store_test.cc atomic_dir_test.cc mpi_world_test.cc json_fields_test.cc malloc_tuning_test.cc
  shared_data_test.cc)
target_link_libraries(store_test PRIVATE vlaf_store vlaf_test_main)
target_compile_definitions(store_test PRIVATE VLAF_MALLOC_TUNABLES="${VLAF_MALLOC_TUNABLES}")
gtest_discover_tests(store_test DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT ${VLAF_TEST_ENV})

add_executable(make_synthetic_store make_synthetic_store.cc)
target_link_libraries(make_synthetic_store PRIVATE vlaf_store)

add_executable(cli_test cli_test.cc)
target_link_libraries(cli_test PRIVATE vlaf_store vlaf_test_main nlohmann_json::nlohmann_json PkgConfig::BLOSC)

# The numpy snippet in docs/store-format.md, run verbatim against a store vlaf wrote.
add_test(NAME store_numpy_snippet
  COMMAND sh -c "rm -rf numpy_store && $<TARGET_FILE:make_synthetic_store> numpy_store 40 && /usr/bin/python3 ${CMAKE_SOURCE_DIR}/tests/store_numpy_test.py ${CMAKE_SOURCE_DIR}/docs/store-format.md $<TARGET_FILE:vlaf> numpy_store && rm -rf numpy_tables && $<TARGET_FILE:vlaf> ingest lerobot ${CMAKE_SOURCE_DIR}/data/pusht_sample --cameras none --out numpy_tables && /usr/bin/python3 ${CMAKE_SOURCE_DIR}/tests/store_numpy_test.py ${CMAKE_SOURCE_DIR}/docs/store-format.md $<TARGET_FILE:vlaf> numpy_tables tables"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})

# The mpirun forms of ingest and embed against one process (Open MPI, 2 ranks, as root here).
add_test(NAME mpi_ingest_embed
  COMMAND ${CMAKE_SOURCE_DIR}/tests/mpi_test.sh $<TARGET_FILE:vlaf> ${CMAKE_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/mpi_test)
set_tests_properties(mpi_ingest_embed PROPERTIES ENVIRONMENT ${VLAF_TEST_ENV})

add_test(NAME torch_free_cli_and_pipeline
  COMMAND /usr/bin/python3 ${CMAKE_SOURCE_DIR}/tests/torch_free_headers_test.py ${CMAKE_SOURCE_DIR})

add_executable(ingest_test ingest_test.cc)
target_link_libraries(ingest_test PRIVATE vlaf_ingest protobuf::libprotobuf vlaf_test_main)
target_compile_definitions(ingest_test PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
gtest_discover_tests(ingest_test DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT ${VLAF_TEST_ENV})

add_executable(parquet_test parquet_test.cc)
target_link_libraries(parquet_test PRIVATE vlaf_ingest vlaf_test_main nlohmann_json::nlohmann_json)
target_compile_definitions(parquet_test PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
gtest_discover_tests(parquet_test DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT ${VLAF_TEST_ENV})
target_sources(parquet_test PRIVATE parquet_fixtures_test.cc)

add_executable(lerobot_test lerobot_test.cc)
target_link_libraries(lerobot_test PRIVATE vlaf_ingest vlaf_test_main nlohmann_json::nlohmann_json ${OpenCV_LIBS})
target_compile_definitions(lerobot_test PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
gtest_discover_tests(lerobot_test DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT ${VLAF_TEST_ENV})
target_sources(ingest_test PRIVATE rlds_synthetic_test.cc zarr_test.cc)
target_link_libraries(ingest_test PRIVATE PkgConfig::BLOSC)
target_link_libraries(ingest_test PRIVATE nlohmann_json::nlohmann_json ZLIB::ZLIB ${OpenCV_LIBS})

add_executable(sim_test sim_test.cc pusht_test.cc rollout_recorder_test.cc)
target_link_libraries(sim_test PRIVATE vlaf_sim vlaf_test_main)
target_compile_definitions(sim_test PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
gtest_discover_tests(sim_test DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT ${VLAF_TEST_ENV})

add_executable(index_test index_test.cc)
target_link_libraries(index_test PRIVATE vlaf_index vlaf_sim vlaf_test_main nlohmann_json::nlohmann_json)
target_compile_definitions(index_test PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
gtest_discover_tests(index_test DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT ${VLAF_TEST_ENV})
target_sources(parquet_test PRIVATE parquet_legacy_list_test.cc)
target_link_libraries(parquet_test PRIVATE PkgConfig::THRIFT)

# The splits tests share stores built once by a CTest fixture (tests/splits_fixture.sh).
set(SPLITS_FIXTURE ${CMAKE_CURRENT_BINARY_DIR}/splits_fixture)
add_test(NAME splits_fixture
  COMMAND ${CMAKE_SOURCE_DIR}/tests/splits_fixture.sh $<TARGET_FILE:vlaf> ${CMAKE_SOURCE_DIR} ${SPLITS_FIXTURE})
set_tests_properties(splits_fixture PROPERTIES FIXTURES_SETUP splits_stores ENVIRONMENT ${VLAF_TEST_ENV})
add_executable(splits_test splits_test.cc contact_rule_test.cc)
target_link_libraries(splits_test PRIVATE vlaf_splits vlaf_ingest protobuf::libprotobuf yaml-cpp vlaf_test_main)
target_compile_definitions(splits_test PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  VLAF_SPLITS_FIXTURE="${SPLITS_FIXTURE}")
gtest_discover_tests(splits_test DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT ${VLAF_TEST_ENV} FIXTURES_REQUIRED splits_stores)
target_compile_definitions(cli_test PRIVATE VLAF_BIN="$<TARGET_FILE:vlaf>"
  VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}" VLAF_SPLITS_FIXTURE="${SPLITS_FIXTURE}")
add_dependencies(cli_test vlaf)
gtest_discover_tests(cli_test DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT ${VLAF_TEST_ENV} FIXTURES_REQUIRED splits_stores)
add_test(NAME splits_report_in_chromium
  COMMAND ${CMAKE_SOURCE_DIR}/tests/report_browser_test.sh $<TARGET_FILE:vlaf> ${SPLITS_FIXTURE}/store
          ${CMAKE_SOURCE_DIR}/configs/requests ${CMAKE_CURRENT_BINARY_DIR}/report_browser)
set_tests_properties(splits_report_in_chromium PROPERTIES FIXTURES_REQUIRED splits_stores ENVIRONMENT ${VLAF_TEST_ENV})

# LibTorch processes start slowly: one binary, few cases.
add_executable(policy_test policy_test.cc)
target_link_libraries(policy_test PRIVATE vlaf_policy vlaf_test_main)
target_compile_definitions(policy_test PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  VLAF_SPLITS_FIXTURE="${SPLITS_FIXTURE}")
gtest_discover_tests(policy_test DISCOVERY_TIMEOUT 120 PROPERTIES ENVIRONMENT ${VLAF_TEST_ENV} FIXTURES_REQUIRED splits_stores)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
add_executable(triage_test triage_test.cc)
target_link_libraries(triage_test PRIVATE vlaf_triage Eigen3::Eigen vlaf_test_main)
target_compile_definitions(triage_test PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  VLAF_SPLITS_FIXTURE="${SPLITS_FIXTURE}")
gtest_discover_tests(triage_test DISCOVERY_TIMEOUT 120 PROPERTIES ENVIRONMENT ${VLAF_TEST_ENV} FIXTURES_REQUIRED splits_stores)

add_executable(unlearn_test unlearn_test.cc)
target_link_libraries(unlearn_test PRIVATE vlaf_unlearn vlaf_test_main)
target_compile_definitions(unlearn_test PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  VLAF_SPLITS_FIXTURE="${SPLITS_FIXTURE}")
gtest_discover_tests(unlearn_test DISCOVERY_TIMEOUT 120 PROPERTIES ENVIRONMENT ${VLAF_TEST_ENV} FIXTURES_REQUIRED splits_stores)

add_test(NAME pipeline_run_resume_report
  COMMAND ${CMAKE_SOURCE_DIR}/tests/pipeline_test.sh $<TARGET_FILE:vlaf> ${CMAKE_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/pipeline_test)
# COST (seconds here): the longest tests start first even in a fresh build directory, where CTest
# has no timings of its own yet (CI's case; byo_policy started last there and ran 4 min alone).
set_tests_properties(pipeline_run_resume_report PROPERTIES TIMEOUT 900 COST 90 ENVIRONMENT ${VLAF_TEST_ENV})

add_executable(pipeline_config_test pipeline_config_test.cc)
target_link_libraries(pipeline_config_test PRIVATE vlaf_pipeline vlaf_ingest vlaf_test_main)
target_compile_definitions(pipeline_config_test PRIVATE VLAF_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
gtest_discover_tests(pipeline_config_test DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT ${VLAF_TEST_ENV})

# scripts/strongest_attack.py's choice of the strongest task-keeping attack, on hand-made robustness files.
add_test(NAME strongest_attack
  COMMAND /usr/bin/python3 ${CMAKE_SOURCE_DIR}/tests/strongest_attack_test.py ${CMAKE_SOURCE_DIR}/scripts/strongest_attack.py)

# python/vlaforget against the C++ readers (same ids and arrays), and its errors on bad input.
add_executable(store_dump store_dump.cc)
target_link_libraries(store_dump PRIVATE vlaf_splits ${OpenCV_LIBS})
add_test(NAME python_reader
  COMMAND /usr/bin/python3 ${CMAKE_SOURCE_DIR}/tests/python_reader_test.py $<TARGET_FILE:store_dump> $<TARGET_FILE:vlaf>
          ${SPLITS_FIXTURE}/store ${CMAKE_CURRENT_BINARY_DIR}/python_reader)
set_tests_properties(python_reader PROPERTIES FIXTURES_REQUIRED splits_stores ENVIRONMENT "${VLAF_PYTHON_TEST_ENV}")

# A policy scripted in plain PyTorch at test time, through vlaf eval (docs/byo-policy.md).
add_test(NAME byo_policy
  COMMAND /usr/bin/python3 ${CMAKE_SOURCE_DIR}/tests/byo_policy_test.py $<TARGET_FILE:vlaf> ${SPLITS_FIXTURE}/store
          ${CMAKE_CURRENT_BINARY_DIR}/byo_policy)
set_tests_properties(byo_policy PROPERTIES FIXTURES_REQUIRED splits_stores COST 250 ENVIRONMENT "${VLAF_PYTHON_TEST_ENV}")
