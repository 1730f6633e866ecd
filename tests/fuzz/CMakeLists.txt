# libFuzzer harnesses (PN4D_FUZZ=ON, clang; scripts/fuzz.sh builds and runs
# them). Every library of the build is compiled with -fsanitize=fuzzer-no-link
# plus ASan and UBSan (the top CMakeLists.txt); each harness links libFuzzer's
# main. pn4d-fuzz-seeds writes their seed corpora from the same writers the
# tests use, so no binary seed is checked in.
function(pn4d_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;DEFINES" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_compile_definitions(${name} PRIVATE ${ARG_DEFINES})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
  add_dependencies(pn4d_fuzzers ${name})
endfunction()

add_custom_target(pn4d_fuzzers)
# The service's input checks and config, without the daemon around them.
add_library(pn4d_fuzz_service STATIC
  ${CMAKE_SOURCE_DIR}/service/frame_validator.cc ${CMAKE_SOURCE_DIR}/service/pointcloud2_decoder.cc
  ${CMAKE_SOURCE_DIR}/service/frame_from_wire.cc ${CMAKE_SOURCE_DIR}/service/frame_pool.cc
  ${CMAKE_SOURCE_DIR}/service/sample_bounds.cc
  ${CMAKE_SOURCE_DIR}/service/batch_validator.cc ${CMAKE_SOURCE_DIR}/service/serve_config.cc)
target_include_directories(pn4d_fuzz_service PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(pn4d_fuzz_service PUBLIC pn4d_wire)
pn4d_add_fuzzer(fuzz_pointcloud2 SOURCES fuzz_pointcloud2.cc LIBS pn4d_fuzz_service)
pn4d_add_fuzzer(fuzz_point_frame SOURCES fuzz_point_frame.cc LIBS pn4d_fuzz_service)
pn4d_add_fuzzer(fuzz_batch_request SOURCES fuzz_batch_request.cc LIBS pn4d_fuzz_service)
pn4d_add_fuzzer(fuzz_model_file SOURCES fuzz_model_file.cc LIBS pn4d_engine)
pn4d_add_fuzzer(fuzz_stamps SOURCES fuzz_stamps.cc LIBS pn4d_engine)
pn4d_add_fuzzer(fuzz_model_config SOURCES fuzz_text_configs.cc LIBS pn4d_engine
                DEFINES PN4D_FUZZ_CONFIG=1)
pn4d_add_fuzzer(fuzz_serve_config SOURCES fuzz_text_configs.cc LIBS pn4d_fuzz_service
                DEFINES PN4D_FUZZ_CONFIG=2)
# The train config's parser and checks need no libtorch: its one source.
pn4d_add_fuzzer(fuzz_train_config SOURCES fuzz_text_configs.cc ${CMAKE_SOURCE_DIR}/train/train_config.cc
                LIBS pn4d_engine pn4d_datasets DEFINES PN4D_FUZZ_CONFIG=3)
pn4d_add_fuzzer(fuzz_hoi4d_h5 SOURCES fuzz_hoi4d_h5.cc LIBS pn4d_datasets)
pn4d_add_fuzzer(fuzz_recording SOURCES fuzz_recording.cc LIBS pn4d_datasets)

add_executable(pn4d-fuzz-seeds fuzz_seeds.cc)
target_include_directories(pn4d-fuzz-seeds PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(pn4d-fuzz-seeds PRIVATE pn4d_wire pn4d_engine pn4d_datasets)
set_target_properties(pn4d-fuzz-seeds PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
add_dependencies(pn4d_fuzzers pn4d-fuzz-seeds)
