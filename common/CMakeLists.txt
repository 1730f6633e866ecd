# pn4d_common: what every pn4d library shares and nothing else: Status, the
# dense tensor types, protobuf text-format parsing, process memory set-up,
# the data-file search path, clocks and report helpers. Depends on protobuf
# and Eigen only.
add_library(pn4d_common STATIC data_path.cc format.cc process_memory.cc rendezvous.cc
                               text_proto.cc)
target_include_directories(pn4d_common PUBLIC ${CMAKE_SOURCE_DIR})
target_compile_definitions(pn4d_common PRIVATE PN4D_INSTALL_DATADIR="${CMAKE_INSTALL_FULL_DATADIR}/pn4d")
target_link_libraries(pn4d_common PUBLIC protobuf::libprotobuf Eigen3::Eigen)
# Eigen takes a GEMM's packing buffers from the stack up to this size and
# from the heap above it. The default (128 KiB) sent the extractor's
# global-level products to malloc once per frame; at 512 KiB the online step
# allocates nothing (tests/engine/step_alloc_test.cc). Threads that step
# have the default 8 MiB stack. PUBLIC, on the library every Eigen user
# links, so that every translation unit instantiating Eigen agrees on it.
target_compile_definitions(pn4d_common PUBLIC EIGEN_STACK_ALLOCATION_LIMIT=524288)
set_target_properties(pn4d_common PROPERTIES POSITION_INDEPENDENT_CODE ON)
