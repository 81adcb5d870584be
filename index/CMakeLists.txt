find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED)  # before faiss: its config forgets it
find_package(faiss REQUIRED)
add_library(vlaf_index STATIC
  boundary_set.cc embedding_file.cc index_store.cc instruction_embedding.cc mismatch_pairs.cc
  pair_scores.cc result_json.cc trajectory_embedding.cc
  vector_index.cc visual_embedding.cc)
target_link_libraries(vlaf_index PUBLIC vlaf_store nlohmann_json::nlohmann_json
  PRIVATE Eigen3::Eigen faiss OpenMP::OpenMP_CXX ${OpenCV_LIBS})
