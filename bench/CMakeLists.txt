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

# The performance record's baselines (docs/performance.md, scripts/perf-service.sh).
add_executable(pn4d-bench-capacity bench_engine_capacity.cc)
target_link_libraries(pn4d-bench-capacity PRIVATE pn4d_engine CLI11::CLI11 Threads::Threads)
if(TARGET pn4d_train)
  add_executable(pn4d-bench-torch bench_torch_eager.cc)
  target_link_libraries(pn4d-bench-torch PRIVATE pn4d_train CLI11::CLI11)
endif()
if(TARGET pn4d_loadgen)
  add_executable(pn4d-bench-dds bench_dds_roundtrip.cc)
  target_link_libraries(pn4d-bench-dds PRIVATE pn4d_loadgen pn4d_dds_common CLI11::CLI11)
endif()
