# pn4d-serve: the DDS streaming service, on the engine and on wire/ (the DDS
# types, participant, QoS and names it shares with the clients).
find_path(PN4D_CONCURRENTQUEUE_DIR concurrentqueue/blockingconcurrentqueue.h REQUIRED)

add_library(pn4d_service STATIC
  stream_ownership.cc
  fleet_membership.cc
  fleet_controller.cc
  serve_config.cc
  frame_validator.cc
  sample_bounds.cc
  batch_validator.cc
  pointcloud2_decoder.cc
  frame_from_wire.cc
  latency_recorder.cc
  session.cc
  frame_processor.cc
  pipeline.cc
  telemetry_report.cc
  batch_service.cc
  rate_limited_log.cc
  dds_service.cc)
target_include_directories(pn4d_service PUBLIC ${CMAKE_SOURCE_DIR})
target_include_directories(pn4d_service SYSTEM PUBLIC ${PN4D_CONCURRENTQUEUE_DIR})
target_link_libraries(pn4d_service PUBLIC pn4d_engine pn4d_wire pn4d_proto spdlog::spdlog
                                          Threads::Threads)

add_executable(pn4d-serve serve_main.cc)
target_link_libraries(pn4d-serve PRIVATE pn4d_service CLI11::CLI11)
install(TARGETS pn4d-serve)
