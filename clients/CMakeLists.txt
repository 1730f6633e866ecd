# The pn4d client library (robots and tools talking to pn4d-serve over DDS)
# and, on it, the `pn4d replay|monitor|batch` commands in cli/client_*_cmd.cc.
# It stands on wire/ and datasets/, never on service/.
add_library(pn4d_clients STATIC client.cc client_flags.cc monitor_table.cc point_cloud2.cc
                                 replay.cc)
target_include_directories(pn4d_clients PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(pn4d_clients PUBLIC pn4d_wire pn4d_datasets CLI11::CLI11 Threads::Threads)
add_subdirectory(loadgen)
