pn4d_add_test(NAME engine_tests
  SOURCES pointnet2_test.cc frame_sampler_test.cc model_file_test.cc online_offline_test.cc
          mamba_reference_test.cc threads_test.cc snapshot_test.cc config_test.cc
          label_margin_test.cc
          step_batch_test.cc bf16_test.cc
          step_rate_test.cc
          windowed_forward_test.cc stamped_forward_test.cc
  LIBS pn4d_engine)
target_include_directories(engine_tests PRIVATE ${CMAKE_SOURCE_DIR})

# Its own binary: it interposes malloc for the whole process.
pn4d_add_test(NAME step_alloc_test
  SOURCES step_alloc_test.cc
  LIBS pn4d_engine ${CMAKE_DL_LIBS})
target_include_directories(step_alloc_test PRIVATE ${CMAKE_SOURCE_DIR})
