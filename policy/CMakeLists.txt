# The torch translation units (model, checkpoint, train, evaluate) take ~30 s each to compile;
# the rest of the stage stays torch-free.
add_library(vlaf_policy STATIC
  action_tokenizer.cc checkpoint.cc config.cc evaluate.cc frame_batches.cc grasp_targets.cc instruction_tokenizer.cc
  film_cnn.cc linear.cc model.cc safetensors.cc state_normalizer.cc train.cc
  module_adapter.cc torchscript_policy.cc evaluate_module.cc)
target_link_libraries(vlaf_policy PUBLIC vlaf_splits vlaf_sim vlaf_store ${TORCH_LIBRARIES}
  nlohmann_json::nlohmann_json
  PRIVATE yaml-cpp spdlog::spdlog ${OpenCV_LIBS} ${CMAKE_DL_LIBS})

# sentencepiece lives in its own deep-bound shared object (see sentencepiece_shim.cc for why).
add_library(vlaf_sentencepiece MODULE sentencepiece_shim.cc)
target_link_libraries(vlaf_sentencepiece PRIVATE PkgConfig::SENTENCEPIECE sentencepiece_train)
target_compile_definitions(vlaf_policy PRIVATE VLAF_SENTENCEPIECE_SHIM="$<TARGET_FILE:vlaf_sentencepiece>")
add_dependencies(vlaf_policy vlaf_sentencepiece)
