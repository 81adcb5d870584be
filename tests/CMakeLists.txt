include(GoogleTest)

# One test binary per stage keeps process start-ups (and link times) few.
add_executable(store_test store_test.cc atomic_dir_test.cc)
target_link_libraries(store_test PRIVATE vlaf_store GTest::gtest_main)
gtest_discover_tests(store_test DISCOVERY_TIMEOUT 60)
