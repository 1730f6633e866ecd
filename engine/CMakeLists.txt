# The PointNet4D inference engine: Eigen + OpenMP, no DDS, no libtorch.
add_library(pn4d_engine STATIC
  model_config.cc
  parameter_contract.cc
  weights.cc
  model_file.cc
  random_model.cc
  nn.cc
  pointnet2.cc
  frame_sampler.cc
  extractor.cc
  mamba.cc
  attention.cc
  temporal.cc
  dense_batch.cc
  bf16.cc
  session_state.cc
  step_rate.cc
  model.cc
  windowed_forward.cc
  stamped_forward.cc)
target_include_directories(pn4d_engine PUBLIC ${CMAKE_SOURCE_DIR})
# EIGEN_STACK_ALLOCATION_LIMIT is set on pn4d_common (common/CMakeLists.txt).
target_compile_definitions(pn4d_engine PUBLIC EIGEN_DONT_PARALLELIZE)
target_link_libraries(pn4d_engine PUBLIC pn4d_common pn4d_proto Eigen3::Eigen OpenMP::OpenMP_CXX)
set_target_properties(pn4d_engine PROPERTIES POSITION_INDEPENDENT_CODE ON)
