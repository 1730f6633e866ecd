pn4d_add_test(NAME train_tests
  SOURCES parity_test.cc network_test.cc pretrain_test.cc schedule_test.cc train_config_test.cc
          class_weights_test.cc batch_test.cc weight_average_test.cc smoothing_test.cc
          dataset_test.cc clip_head_test.cc model_soup_test.cc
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

# The binary re-runs itself with OMP_WAIT_POLICY=PASSIVE unless the user set
# a policy (train/runtime.h); the run log names the policy in force.
add_test(NAME train_cli.SetsPassiveOpenMpWait
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/openmp_wait_test.sh $<TARGET_FILE:pn4d-train> PASSIVE
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
add_test(NAME train_cli.KeepsTheUsersOpenMpWait
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/openmp_wait_test.sh $<TARGET_FILE:pn4d-train> ACTIVE ACTIVE
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
