# pn4d-serve: the DDS streaming service, on the engine and on wire/ (the DDS
# types, participant, QoS and names it shares with the clients).
find_path(PN4D_CONCURRENTQUEUE_DIR concurrentqueue/blockingconcurrentqueue.h REQUIRED)

add_library(pn4d_service STATIC
  stream_ownership.cc
  label_gate.cc
  instance_releaser.cc
  fleet_membership.cc
  fleet_controller.cc
  serve_config.cc
  frame_validator.cc
  sample_bounds.cc
  batch_validator.cc
  pointcloud2_decoder.cc
  frame_from_wire.cc
  frame_pool.cc
  latency_recorder.cc
  read_epoch.cc
  session.cc
  session_prewarm.cc
  session_table.cc
  frame_processor.cc
  pipeline.cc
  telemetry_report.cc
  batch_service.cc
  rate_limited_log.cc
  dds_service.cc
  recording_store.cc
  store_range.cc)
target_include_directories(pn4d_service PUBLIC ${CMAKE_SOURCE_DIR})
target_include_directories(pn4d_service SYSTEM PUBLIC ${PN4D_CONCURRENTQUEUE_DIR})
target_link_libraries(pn4d_service PUBLIC pn4d_engine pn4d_wire pn4d_datasets pn4d_proto spdlog::spdlog
                                          Threads::Threads)

# /healthz, /readyz and /metrics (docs/design/metrics.md): prometheus-cpp's
# pull exposer, CivetWeb underneath (Debian prometheus-cpp-dev).
find_package(prometheus-cpp CONFIG REQUIRED)
find_package(civetweb CONFIG REQUIRED)
add_library(pn4d_metrics_http STATIC metrics_http.cc)
target_link_libraries(pn4d_metrics_http PUBLIC pn4d_service prometheus-cpp::pull prometheus-cpp::core
                                        civetweb::civetweb civetweb::civetweb-cpp)

add_executable(pn4d-serve serve_main.cc)
target_link_libraries(pn4d-serve PRIVATE pn4d_service pn4d_metrics_http CLI11::CLI11)
install(TARGETS pn4d-serve)
