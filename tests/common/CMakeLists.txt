# common/: the percentile rule against brute force, JSON quoting, the data
# search path's order.
pn4d_add_test(NAME common_unit_test SOURCES format_test.cc data_path_test.cc rendezvous_test.cc LIBS pn4d_common)
target_compile_definitions(common_unit_test PRIVATE PN4D_TEST_INSTALL_DATADIR="${CMAKE_INSTALL_FULL_DATADIR}/pn4d")
