# The pn4d binary. Command files register themselves (cli/commands.h); the
# client commands are linked in when the service and clients are built.
# Relabelling a ROS 2 bag offline (`pn4d batch --bag`): engine + datasets, no DDS.
add_library(pn4d_bag_batch STATIC bag_batch.cc)
target_include_directories(pn4d_bag_batch PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(pn4d_bag_batch PUBLIC pn4d_engine pn4d_datasets)

set(PN4D_CLI_SOURCES main.cc commands.cc infer_cmd.cc init_model_cmd.cc synth_cmd.cc view_cmd.cc)
set(PN4D_CLI_LIBS pn4d_engine pn4d_datasets pn4d_bag_batch CLI11::CLI11)
if(PN4D_BUILD_SERVICE)
  list(APPEND PN4D_CLI_SOURCES client_batch_cmd.cc client_discovery_cmd.cc client_loadgen_cmd.cc
       client_monitor_cmd.cc client_replay_cmd.cc)
  list(APPEND PN4D_CLI_LIBS pn4d_clients pn4d_loadgen)
endif()
add_executable(pn4d ${PN4D_CLI_SOURCES})
target_include_directories(pn4d PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(pn4d PRIVATE ${PN4D_CLI_LIBS})
install(TARGETS pn4d)
