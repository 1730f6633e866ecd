# pn4d_loadgen: the load generator behind `pn4d loadgen` (simulated robot
# fleets against pn4d-serve), its latency histogram and its reports.
add_library(pn4d_loadgen STATIC latency_histogram.cc loadgen_frames.cc loadgen.cc loadgen_report.cc)
target_include_directories(pn4d_loadgen PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(pn4d_loadgen PUBLIC pn4d_clients pn4d_datasets)
