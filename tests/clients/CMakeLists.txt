# Client tests: the monitor table as a pure unit test, and the real
# `pn4d replay|monitor|batch` processes against a real pn4d-serve inside a
# private network namespace.
pn4d_add_test(NAME clients_unit_test SOURCES monitor_table_test.cc LIBS pn4d_clients)

pn4d_add_netns_test(NAME clients_e2e_test TIMEOUT 180
  SOURCES clients_e2e_test.cc
  LIBS pn4d_service_testing pn4d_engine)
target_compile_definitions(clients_e2e_test PRIVATE PN4D_CLI_BIN="$<TARGET_FILE:pn4d>")
add_dependencies(clients_e2e_test pn4d pn4d-serve)

# The load generator (clients/loadgen): its histogram against exact
# percentiles, and the CI smoke check of `pn4d loadgen` against a real
# pn4d-serve in a private network namespace (lost = 0, every stream labelled).
pn4d_add_test(NAME loadgen_histogram_test SOURCES latency_histogram_test.cc LIBS pn4d_loadgen)
add_test(NAME loadgen_smoke
         COMMAND ${CMAKE_SOURCE_DIR}/scripts/netns-exec.sh ${CMAKE_SOURCE_DIR}/scripts/loadgen-smoke.sh
                 ${CMAKE_BINARY_DIR}/bin
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(loadgen_smoke PROPERTIES TIMEOUT 60)

# The CDR that bags hold (datasets/ros_cdr.h) against Fast DDS's serialiser.
pn4d_add_test(NAME ros_cdr_interop_test SOURCES ros_cdr_interop_test.cc
  LIBS pn4d_wire_types pn4d_datasets)
