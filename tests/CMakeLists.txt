# Unit and integration tests. Each component keeps its tests in its own
# folder; integration tests that open sockets or DDS participants run inside a
# private network namespace (see pn4d_add_netns_test).
include(GoogleTest)

# A fuzzing build holds the harnesses alone (tests/fuzz, scripts/fuzz.sh).
if(PN4D_FUZZ)
  add_subdirectory(fuzz)
  return()
endif()

# pn4d_add_test(NAME name SOURCES ... LIBS ...): one GoogleTest binary, each
# TEST registered with ctest.
function(pn4d_add_test)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;LIBS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SOURCES})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  set_target_properties(${ARG_NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  gtest_discover_tests(${ARG_NAME} WORKING_DIRECTORY ${CMAKE_SOURCE_DIR} DISCOVERY_TIMEOUT 60)
endfunction()

# pn4d_add_netns_test(NAME name SOURCES ... LIBS ...): as above, but the whole
# binary runs as one ctest inside `unshare -n` (loopback only), so DDS
# discovery never leaves the machine.
function(pn4d_add_netns_test)
  cmake_parse_arguments(ARG "" "NAME;TIMEOUT" "SOURCES;LIBS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SOURCES})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  set_target_properties(${ARG_NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  add_test(NAME ${ARG_NAME}
           COMMAND ${CMAKE_SOURCE_DIR}/scripts/netns-exec.sh $<TARGET_FILE:${ARG_NAME}>
           WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
  if(ARG_TIMEOUT)
    set_tests_properties(${ARG_NAME} PROPERTIES TIMEOUT ${ARG_TIMEOUT})
  endif()
endfunction()

# A component's tests are built when the component is (PN4D_BUILD_TRAIN,
# PN4D_BUILD_SERVICE, PN4D_ENGINE_ONLY switch some off).
foreach(component common engine datasets train service clients)
  if(TARGET pn4d_${component})
    add_subdirectory(${component})
  endif()
endforeach()

# `pn4d batch --bag`: relabelling a ROS 2 bag offline, against Model::Forward.
if(TARGET pn4d_bag_batch)
  pn4d_add_test(NAME cli_bag_batch_test SOURCES cli/bag_batch_test.cc LIBS pn4d_bag_batch)
endif()

# The pn4d command line, end to end.
if(TARGET pn4d)
  add_test(NAME infer_cli COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli/infer_cli_test.sh $<TARGET_FILE:pn4d>)
endif()

# The folder boundaries (docs/design.md): the CI check holds them.
add_test(NAME layout_check COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli/layout_check_test.sh)

# The Kubernetes manifests against the API's schema (docs/deploy.md).
add_test(NAME k8s_manifests_check
         COMMAND ${CMAKE_SOURCE_DIR}/scripts/check-k8s.py ${CMAKE_SOURCE_DIR}/deploy/k8s/pn4d-config.yaml
                 ${CMAKE_SOURCE_DIR}/deploy/k8s/pn4d-discovery.yaml
                 ${CMAKE_SOURCE_DIR}/deploy/k8s/pn4d-serve.yaml
                 ${CMAKE_SOURCE_DIR}/deploy/k8s/pn4d-fleet.yaml)

# An installed pn4d finds its presets and shipped models (common/data_path.h).
if(TARGET pn4d)
  add_test(NAME install_data_path COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli/install_test.sh ${CMAKE_BINARY_DIR})
endif()
