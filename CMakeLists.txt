cmake_minimum_required(VERSION 3.25)
project(vlaforget VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_compile_options(-Wall -Wextra)

find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(Protobuf REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)

include_directories(${CMAKE_SOURCE_DIR})

# Stages, in the direction data flows. Each folder is one library with one public header.
add_subdirectory(util)
add_subdirectory(store)
add_subdirectory(ingest)
add_subdirectory(cli)

include(CTest)
if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()

option(VLAF_BUILD_BENCH "Build the benchmarks in bench/" ON)
if(VLAF_BUILD_BENCH)
  add_subdirectory(bench)
endif()
