# Google Benchmark micro-benchmarks. Each binary prints its table with the
# ratio to a baseline measured in the same run.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench_engine.cc)
  add_executable(pn4d-bench-engine bench_engine.cc)
  target_link_libraries(pn4d-bench-engine PRIVATE pn4d_engine benchmark::benchmark)
endif()

if(TARGET pn4d_datasets AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench_synth.cc)
  add_executable(pn4d-bench-synth bench_synth.cc)
  target_link_libraries(pn4d-bench-synth PRIVATE pn4d_datasets pn4d_engine benchmark::benchmark)
endif()
