cmake_minimum_required(VERSION 3.25)
project(vlaforget VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_compile_options(-Wall -Wextra)
# Position-independent code everywhere, executables included: a PIE executable gets copy
# relocations for libstdc++'s std::cout / std::cerr, and the deep-bound sentencepiece shim
# (policy/sentencepiece_shim.cc) would then write to an uninitialised copy of them.
add_compile_options(-fPIC)

find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio objdetect)
find_package(Protobuf REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
pkg_check_modules(THRIFT REQUIRED IMPORTED_TARGET thrift)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
pkg_check_modules(BLOSC REQUIRED IMPORTED_TARGET blosc)
find_package(Snappy REQUIRED)
find_package(zstd REQUIRED)
find_package(Torch REQUIRED)  # imported targets are directory-scoped: found here for every stage
# Which LibTorch decides which TorchScript files load (docs/byo-policy.md): say it.
message(STATUS "LibTorch ${Torch_VERSION} (${Torch_DIR})")
pkg_check_modules(SENTENCEPIECE REQUIRED IMPORTED_TARGET sentencepiece)
# Open MPI: the same binaries run as one process or as the ranks of an mpirun / srun job.
set(MPI_CXX_SKIP_MPICXX ON)  # the C API from C++; not the deprecated C++ bindings
find_package(MPI REQUIRED COMPONENTS CXX)

include_directories(${CMAKE_SOURCE_DIR})

option(VLAF_FUZZ "Build the libFuzzer targets in fuzz/ (clang)" OFF)
if(VLAF_FUZZ)
  # Instrument the libraries too, so the fuzzer sees coverage and sanitizers see the readers.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all -g)
  add_link_options(-fsanitize=address,undefined)
endif()

# Stages, in the direction data flows. Each folder is one library. Its stage header, named for the
# folder (store/store.h, ingest/ingest.h, ...), says what the stage does and holds its entry points;
# its other headers are one concept each, and a later stage may include those it uses.
#
# The stages' libraries compile as unity translation units, VLAF_UNITY_BATCH sources each: most
# of a stage's compile time is instantiating the same LibTorch, OpenCV and JSON templates once
# per source (vlaf builds 2.1x faster on 2 cores: docs/results/2026-12-25-unity-build.md). Turn
# it off to rebuild one source alone while editing it; the CLI, tests and benchmarks always
# compile file by file.
option(VLAF_UNITY_BUILD "Compile the stages' libraries as unity translation units" ON)
set(VLAF_UNITY_BATCH 8 CACHE STRING "Sources per unity translation unit")
set(CMAKE_UNITY_BUILD ${VLAF_UNITY_BUILD})
set(CMAKE_UNITY_BUILD_BATCH_SIZE ${VLAF_UNITY_BATCH})
add_subdirectory(util)
add_subdirectory(store)
add_subdirectory(ingest)
add_subdirectory(sim)
add_subdirectory(index)
add_subdirectory(splits)
add_subdirectory(policy)
add_subdirectory(triage)
add_subdirectory(unlearn)
add_subdirectory(pipeline)
set(CMAKE_UNITY_BUILD OFF)
add_subdirectory(cli)

include(CTest)
if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()

if(VLAF_FUZZ)
  add_subdirectory(fuzz)
endif()

option(VLAF_BUILD_BENCH "Build the benchmarks in bench/" ON)
if(VLAF_BUILD_BENCH)
  add_subdirectory(bench)
endif()
