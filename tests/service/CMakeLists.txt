# Service tests: pure unit tests of the pipeline pieces, and end-to-end tests
# that run the real pn4d-serve process and real clients inside a private
# network namespace (pn4d_add_netns_test).
add_library(pn4d_service_testing STATIC test_model.cc serve_process.cc)
target_link_libraries(pn4d_service_testing PUBLIC pn4d_engine GTest::gtest)
target_compile_definitions(pn4d_service_testing PRIVATE PN4D_SERVE_BIN="$<TARGET_FILE:pn4d-serve>"
                                                     PN4D_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(pn4d_service_testing pn4d-serve)

pn4d_add_test(NAME service_unit_test
  SOURCES bounded_ring_test.cc latency_recorder_test.cc frame_validator_test.cc
          pointcloud2_decoder_test.cc serve_config_test.cc pipeline_test.cc batch_service_test.cc
          sample_bounds_test.cc recording_store_test.cc read_epoch_test.cc
  LIBS pn4d_service pn4d_service_testing)

# Oversized and malformed samples against the real daemon
# (docs/design/hostile-input.md).
pn4d_add_netns_test(NAME hostile_input_e2e_test TIMEOUT 120
  SOURCES hostile_input_e2e_test.cc
  LIBS pn4d_service pn4d_clients pn4d_service_testing)

pn4d_add_netns_test(NAME serve_e2e_test TIMEOUT 180
  SOURCES serve_e2e_test.cc
  LIBS pn4d_service pn4d_clients pn4d_service_testing)

# The fleet: several real replicas sharing streams, joining, restarting and
# dying (docs/design/fleet.md).
pn4d_add_netns_test(NAME fleet_e2e_test TIMEOUT 480
  SOURCES fleet_e2e_test.cc
  LIBS pn4d_service pn4d_clients pn4d_service_testing)

# Second-vendor interop (Debian cyclonedds-dev): Cyclone DDS as a ROS 2 node
# would use it, against the real service over UDP loopback.
find_package(CycloneDDS QUIET)
if(CycloneDDS_FOUND)
  enable_language(C)  # idlc generates C
  # Renamed copy: the Fast DDS types already own "sensor_msgs_pointcloud2.h".
  configure_file(${CMAKE_SOURCE_DIR}/idl/sensor_msgs_pointcloud2.idl
                 ${CMAKE_CURRENT_BINARY_DIR}/cyclone_sensor_msgs.idl COPYONLY)
  idlc_generate(TARGET pn4d_cyclone_types
    FILES ${CMAKE_CURRENT_BINARY_DIR}/cyclone_sensor_msgs.idl
          ${CMAKE_CURRENT_SOURCE_DIR}/cyclone/pn4d_msgs_frame_labels.idl
    WARNINGS no-implicit-extensibility)
  pn4d_add_netns_test(NAME cyclone_interop_test TIMEOUT 120
    SOURCES cyclone/cyclone_interop_test.cc
    LIBS pn4d_cyclone_types CycloneDDS::ddsc pn4d_service_testing pn4d_service)
  # The "no credentials" peer of docs/design/security.md: plain Cyclone
  # against a secure service (Debian's Cyclone has no security plugins).
  pn4d_add_netns_test(NAME cyclone_security_test TIMEOUT 120
    SOURCES cyclone/cyclone_security_test.cc
    LIBS pn4d_cyclone_types CycloneDDS::ddsc pn4d_service_testing pn4d_service pn4d_clients)
  target_compile_definitions(cyclone_security_test PRIVATE PN4D_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endif()

# The fleet's pieces (docs/design/fleet.md): ownership, the frames' filter
# functions, hand-over and adoption in the pipeline; no DDS participant.
pn4d_add_test(NAME fleet_unit_test
  SOURCES fleet_unit_test.cc label_gate_test.cc
  LIBS pn4d_service pn4d_service_testing)

# The same file with the filter class run inside a real participant (a
# ContentFilteredTopic), so in a private network namespace; only those tests.
pn4d_add_netns_test(NAME fleet_filter_netns_test TIMEOUT 60
  SOURCES fleet_unit_test.cc
  LIBS pn4d_service pn4d_service_testing)
target_compile_definitions(fleet_filter_netns_test PRIVATE PN4D_FLEET_FILTER_IN_PARTICIPANT)
set_tests_properties(fleet_filter_netns_test PROPERTIES ENVIRONMENT "GTEST_FILTER=FleetFilterClass.*")

# Discovery without multicast: two `pn4d discovery` servers, either serves.
add_test(NAME discovery_server_test
         COMMAND ${CMAKE_SOURCE_DIR}/scripts/netns-exec.sh
                 ${CMAKE_CURRENT_SOURCE_DIR}/discovery_server_test.sh ${CMAKE_BINARY_DIR}/bin
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(discovery_server_test PROPERTIES TIMEOUT 120)

# scripts/netns-exec.sh confines shared memory too: two commands on one
# domain over pn4d_shm, in two namespaces, do not discover each other.
add_test(NAME netns_isolation_test
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/netns_isolation_test.sh ${CMAKE_BINARY_DIR}/bin
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(netns_isolation_test PROPERTIES TIMEOUT 60)

# The fleet across network-namespace hosts, and writer-side filtering.
add_test(NAME fleet_hosts_test
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/fleet_hosts_test.sh ${CMAKE_BINARY_DIR}
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(fleet_hosts_test PROPERTIES TIMEOUT 180)

# The fleet over UDP alone across hosts, as containers run it: samples over
# one datagram (96 KB frames, states) and a hand-over.
add_test(NAME fleet_udp_hosts_test
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/fleet_udp_hosts_test.sh ${CMAKE_BINARY_DIR}
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(fleet_udp_hosts_test PROPERTIES TIMEOUT 180)

# Joins, rolling restarts, kills and a partition, each replica on a
# network-namespace host of its own.
add_test(NAME fleet_partition_test
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/fleet_partition_test.sh ${CMAKE_BINARY_DIR}
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(fleet_partition_test PROPERTIES TIMEOUT 300)

# /healthz, /readyz and /metrics, scraped by a real Prometheus server.
add_test(NAME metrics_prometheus_test
         COMMAND ${CMAKE_SOURCE_DIR}/scripts/netns-exec.sh
                 ${CMAKE_CURRENT_SOURCE_DIR}/metrics_prometheus_test.sh ${CMAKE_BINARY_DIR}/bin
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(metrics_prometheus_test PROPERTIES TIMEOUT 180)

# DDS Security (docs/design/security.md): the real service with --security,
# a PKI made by scripts/pki.sh, and participants with and without (or with
# bad) credentials.
pn4d_add_netns_test(NAME security_e2e_test TIMEOUT 240
  SOURCES security_e2e_test.cc
  LIBS pn4d_service pn4d_clients pn4d_service_testing)
add_dependencies(security_e2e_test pn4d)
target_compile_definitions(security_e2e_test PRIVATE PN4D_SERVE_BIN="$<TARGET_FILE:pn4d-serve>"
                                                   PN4D_CLI_BIN="$<TARGET_FILE:pn4d>"
                                                   PN4D_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

# The overload soak's hostile peer (scripts/soak.sh): every oversized and
# malformed input class at a steady rate, and the service's final counters.
add_executable(pn4d-hostile-peer hostile_peer.cc)
target_link_libraries(pn4d-hostile-peer PRIVATE pn4d_clients pn4d_wire CLI11::CLI11)
set_target_properties(pn4d-hostile-peer PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)

# The labels writer's instances of ended streams, freed while readers
# acknowledge (service/instance_releaser.h), over real DDS.
pn4d_add_netns_test(NAME instance_releaser_test TIMEOUT 120
  SOURCES instance_releaser_test.cc
  LIBS pn4d_service pn4d_service_testing)

# Heap allocations per frame of the frame path, every thread counted
# (docs/design/admission.md). Its own binary: it interposes malloc for the
# whole process.
pn4d_add_test(NAME pipeline_alloc_test
  SOURCES pipeline_alloc_test.cc
  LIBS pn4d_service pn4d_service_testing ${CMAKE_DL_LIBS})
target_include_directories(pipeline_alloc_test PRIVATE ${CMAKE_SOURCE_DIR})

# pipeline.prewarm_sessions: page faults of the first sessions with and
# without it. Its own binary: the memory must be fresh when it starts.
pn4d_add_test(NAME session_prewarm_test
  SOURCES session_prewarm_test.cc
  LIBS pn4d_service pn4d_service_testing)
target_include_directories(session_prewarm_test PRIVATE ${CMAKE_SOURCE_DIR})
