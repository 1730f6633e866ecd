# Protobuf contracts: the model file (and later config and recordings).
set(PN4D_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/pn4d/proto)
file(MAKE_DIRECTORY ${PN4D_PROTO_OUT})

set(PN4D_PROTOS model_file.proto wire_config.proto serve_config.proto recording.proto train_config.proto)
set(PN4D_PROTO_SRCS)
foreach(proto ${PN4D_PROTOS})
  get_filename_component(stem ${proto} NAME_WE)
  set(cc ${PN4D_PROTO_OUT}/${stem}.pb.cc)
  set(h ${PN4D_PROTO_OUT}/${stem}.pb.h)
  add_custom_command(
    OUTPUT ${cc} ${h}
    COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR} --cpp_out=${PN4D_PROTO_OUT}
            ${CMAKE_CURRENT_SOURCE_DIR}/${proto}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${proto}
    COMMENT "protoc ${proto}")
  list(APPEND PN4D_PROTO_SRCS ${cc})
endforeach()

add_library(pn4d_proto STATIC ${PN4D_PROTO_SRCS})
target_include_directories(pn4d_proto SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(pn4d_proto PUBLIC protobuf::libprotobuf)
target_compile_options(pn4d_proto PRIVATE -w)
set_target_properties(pn4d_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
