# pn4d-train: the libtorch trainer (the PointNet4D network for training,
# supervised tasks, 4DMAP pretraining, export to the engine's model file).
# libtorch headers come in through the imported `torch` target as SYSTEM
# includes. Every TU that includes ATen costs ~10 s to compile here (one
# with torch/optim ~20 s), so headers include only <ATen/core/Tensor.h>.
# GLOBAL: the tests link `torch` from another directory.
find_package(Torch REQUIRED GLOBAL)

add_library(pn4d_train STATIC
  params.cc
  torch_extractor.cc
  torch_mamba.cc
  torch_attention.cc
  network.cc
  model_io.cc
  train_config.cc
  dataset.cc
  batch.cc
  class_weights.cc
  smoothing.cc
  clip_head.cc
  weight_average.cc
  model_soup.cc
  evaluate.cc
  pretrain.cc
  schedule.cc
  progress.cc
  run_log.cc
  trainer.cc
  runtime.cc)
target_include_directories(pn4d_train PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(pn4d_train PUBLIC pn4d_engine pn4d_datasets torch)
# The export records the source commit (git, at run time) of the tree it was built from.
target_compile_definitions(pn4d_train PRIVATE PN4D_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

add_executable(pn4d-train main.cc)
target_link_libraries(pn4d-train PRIVATE pn4d_train CLI11::CLI11)
install(TARGETS pn4d-train)
