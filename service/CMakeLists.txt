# pn4d-serve: the DDS streaming service. The DDS types are generated from
# idl/*.idl by fastddsgen at build time into the build tree; generated code is
# compiled without our warning flags and included as SYSTEM headers.
find_package(fastcdr REQUIRED)
find_package(fastrtps REQUIRED)
find_program(FASTDDSGEN fastddsgen REQUIRED)

set(PN4D_IDLS pn4d_frames pn4d_labels pn4d_telemetry pn4d_batch sensor_msgs_pointcloud2)
set(PN4D_DDS_OUT ${CMAKE_CURRENT_BINARY_DIR}/dds)
file(MAKE_DIRECTORY ${PN4D_DDS_OUT})
set(PN4D_DDS_SRCS)
foreach(idl ${PN4D_IDLS})
  set(outs ${PN4D_DDS_OUT}/${idl}.cxx ${PN4D_DDS_OUT}/${idl}.h ${PN4D_DDS_OUT}/${idl}PubSubTypes.cxx
           ${PN4D_DDS_OUT}/${idl}PubSubTypes.h)
  add_custom_command(
    OUTPUT ${outs}
    COMMAND ${FASTDDSGEN} -replace -d ${PN4D_DDS_OUT} -I ${CMAKE_SOURCE_DIR}/idl
            ${CMAKE_SOURCE_DIR}/idl/${idl}.idl > /dev/null
    DEPENDS ${CMAKE_SOURCE_DIR}/idl/${idl}.idl
    COMMENT "fastddsgen ${idl}.idl")
  list(APPEND PN4D_DDS_SRCS ${PN4D_DDS_OUT}/${idl}.cxx ${PN4D_DDS_OUT}/${idl}PubSubTypes.cxx)
endforeach()

# The generated types, shared by the service and the clients.
add_library(pn4d_dds_types STATIC ${PN4D_DDS_SRCS})
target_include_directories(pn4d_dds_types SYSTEM PUBLIC ${PN4D_DDS_OUT})
target_link_libraries(pn4d_dds_types PUBLIC fastrtps fastcdr)
target_compile_options(pn4d_dds_types PRIVATE -w)
set_target_properties(pn4d_dds_types PROPERTIES POSITION_INDEPENDENT_CODE ON)

# Profiles and participant setup shared by the service and the clients.
add_library(pn4d_dds_common STATIC dds_participant.cc dds_qos.cc topic_names.cc)
target_include_directories(pn4d_dds_common PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(pn4d_dds_common PUBLIC pn4d_dds_types pn4d_proto)

find_path(PN4D_CONCURRENTQUEUE_DIR concurrentqueue/blockingconcurrentqueue.h REQUIRED)

add_library(pn4d_service STATIC
  serve_config.cc
  frame_validator.cc
  pointcloud2_decoder.cc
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
target_link_libraries(pn4d_service PUBLIC pn4d_engine pn4d_dds_common pn4d_proto spdlog::spdlog
                                          Threads::Threads)

add_executable(pn4d-serve serve_main.cc)
target_link_libraries(pn4d-serve PRIVATE pn4d_service CLI11::CLI11)
