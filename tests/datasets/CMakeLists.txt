# Datasets: metrics against hand-worked examples, the ray caster against brute
# force, Synth4D's properties, HDF5 and recording round trips and every
# rejected input.
pn4d_add_test(NAME datasets_metrics_test SOURCES metrics_test.cc LIBS pn4d_datasets)
pn4d_add_test(NAME datasets_raycast_test SOURCES raycast_test.cc LIBS pn4d_datasets)
pn4d_add_test(NAME datasets_synth4d_test SOURCES synth4d_test.cc LIBS pn4d_datasets)
pn4d_add_test(NAME datasets_hoi4d_h5_test SOURCES hoi4d_h5_test.cc LIBS pn4d_datasets pn4d_hdf5)
pn4d_add_test(NAME datasets_recording_test SOURCES recording_test.cc LIBS pn4d_datasets)
pn4d_add_test(NAME datasets_rosbag2_test SOURCES rosbag2_test.cc LIBS pn4d_datasets)
pn4d_add_test(NAME datasets_augment_test SOURCES augment_test.cc LIBS pn4d_datasets)
if(TARGET pn4d)
  add_test(NAME datasets_cli_test
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh $<TARGET_FILE:pn4d>)
endif()
