find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED)  # before faiss: its config forgets it
find_package(faiss REQUIRED)
add_library(vlaf_index STATIC
  boundary_set.cc embedding_file.cc hnswlib_index.cc index_store.cc instruction_embedding.cc mismatch_pairs.cc neighbour_search.cc
  pair_scores.cc result_json.cc trajectory_embedding.cc
  vector_index.cc visual_embedding.cc)
target_link_libraries(vlaf_index PUBLIC vlaf_store nlohmann_json::nlohmann_json
  PRIVATE Eigen3::Eigen faiss OpenMP::OpenMP_CXX ${OpenCV_LIBS})

# hnswlib picks its distance kernels at compile time (__AVX__, __AVX512F__), unlike FAISS, so its
# one file is compiled for the vector units of the machine that builds it, when it has them.
file(READ /proc/cpuinfo VLAF_CPUINFO LIMIT 65536)
if(VLAF_CPUINFO MATCHES " avx2 " AND VLAF_CPUINFO MATCHES " fma ")
  set_source_files_properties(hnswlib_index.cc PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
endif()
