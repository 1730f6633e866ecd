# Google Benchmark micro-benchmarks. Each binary prints its table with the
# ratio to a baseline measured in the same run.
add_executable(pn4d-bench-engine bench_engine.cc)
target_link_libraries(pn4d-bench-engine PRIVATE pn4d_engine benchmark::benchmark)

# The performance record's baselines (docs/performance.md, scripts/perf-service.sh).
add_executable(pn4d-bench-capacity bench_engine_capacity.cc)
target_link_libraries(pn4d-bench-capacity PRIVATE pn4d_engine CLI11::CLI11 Threads::Threads)

if(PN4D_ENGINE_ONLY)
  return()
endif()
# The balanced assignment's cost per frame and per change (docs/design/fleet.md).
add_executable(pn4d-bench-assignment bench_assignment.cc)
target_link_libraries(pn4d-bench-assignment PRIVATE pn4d_common benchmark::benchmark)
# The accuracy cost of a replication-1 failover (docs/design/fleet.md).
add_executable(pn4d-bench-failover failover_accuracy.cc)
target_link_libraries(pn4d-bench-failover PRIVATE pn4d_datasets pn4d_engine CLI11::CLI11)
# Hold against carry: what separates them at 1,024 points (docs/results.md).
add_executable(pn4d-hold-carry hold_carry.cc)
target_link_libraries(pn4d-hold-carry PRIVATE pn4d_datasets CLI11::CLI11)
add_executable(pn4d-bench-synth bench_synth.cc)
target_link_libraries(pn4d-bench-synth PRIVATE pn4d_datasets pn4d_engine benchmark::benchmark)
if(PN4D_BUILD_TRAIN)
  add_executable(pn4d-bench-torch bench_torch_eager.cc)
  target_link_libraries(pn4d-bench-torch PRIVATE pn4d_train CLI11::CLI11)
endif()
if(PN4D_BUILD_SERVICE)
  add_executable(pn4d-bench-dds bench_dds_roundtrip.cc)
  target_link_libraries(pn4d-bench-dds PRIVATE pn4d_loadgen pn4d_wire CLI11::CLI11)
endif()
