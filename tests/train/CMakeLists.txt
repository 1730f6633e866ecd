pn4d_add_test(NAME train_tests
  SOURCES parity_test.cc network_test.cc pretrain_test.cc schedule_test.cc train_config_test.cc
          test_util.cc
  LIBS pn4d_train)
target_include_directories(train_tests PRIVATE ${CMAKE_SOURCE_DIR})

# A real (short) training run: kept in its own binary so that it can be
# skipped with `ctest -E smoke`.
pn4d_add_test(NAME train_smoke_test SOURCES smoke_test.cc LIBS pn4d_train)
target_include_directories(train_smoke_test PRIVATE ${CMAKE_SOURCE_DIR})

# The caching allocator is process-wide once installed: its own binary.
pn4d_add_test(NAME train_runtime_test SOURCES runtime_test.cc LIBS pn4d_train)
target_include_directories(train_runtime_test PRIVATE ${CMAKE_SOURCE_DIR})
