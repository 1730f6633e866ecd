# pn4d_wire: what pn4d-serve and its clients share on the wire. The DDS types
# are generated from idl/*.idl by fastddsgen at build time into the build
# tree (compiled without our warning flags, included as SYSTEM headers);
# participant creation from XML profiles, QoS, and topic and type names sit
# on them. The topic/QoS config schema is idl/wire_config.proto.
find_package(fastcdr REQUIRED)
find_package(fastrtps REQUIRED)
find_program(FASTDDSGEN fastddsgen REQUIRED)

set(PN4D_IDLS pn4d_frames pn4d_labels pn4d_telemetry pn4d_batch pn4d_fleet sensor_msgs_pointcloud2)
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

add_library(pn4d_wire_types STATIC ${PN4D_DDS_SRCS})
target_include_directories(pn4d_wire_types SYSTEM PUBLIC ${PN4D_DDS_OUT})
target_link_libraries(pn4d_wire_types PUBLIC fastrtps fastcdr)
target_compile_options(pn4d_wire_types PRIVATE -w)
set_target_properties(pn4d_wire_types PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_library(pn4d_wire STATIC fleet_filter.cc participant.cc qos.cc security.cc topic_names.cc)
target_include_directories(pn4d_wire PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(pn4d_wire PUBLIC pn4d_wire_types pn4d_common pn4d_proto)
# DDS Security: OpenSSL verifies a participant's own credentials before
# Fast DDS does, so that a refusal names the file and the reason.
find_package(OpenSSL REQUIRED)
target_link_libraries(pn4d_wire PRIVATE OpenSSL::Crypto)
