# Datasets: the Synth4D generator, HOI4D-layout HDF5 files, stream
# recordings, augmentations and the evaluation metrics. On common/ only:
# nothing of the engine, DDS or libtorch.
# FindHDF5 probes its C wrapper with a C compile, so C must be enabled.
enable_language(C)
find_package(HDF5 REQUIRED COMPONENTS C)
# A global target for the C library, so tests can write raw HOI4D files too.
add_library(pn4d_hdf5 INTERFACE)
target_include_directories(pn4d_hdf5 SYSTEM INTERFACE ${HDF5_INCLUDE_DIRS})
target_compile_definitions(pn4d_hdf5 INTERFACE ${HDF5_DEFINITIONS})
target_link_libraries(pn4d_hdf5 INTERFACE ${HDF5_C_LIBRARIES})

add_library(pn4d_datasets STATIC
  augment.cc
  crc32.cc
  episode.cc
  hdf5_handle.cc
  hoi4d_h5_reader.cc
  hoi4d_h5_writer.cc
  metrics.cc
  raycast.cc
  recording.cc
  ros_cdr.cc
  rosbag2_sqlite.cc
  synth4d.cc
  synth4d_classes.cc
  synth4d_scene.cc
  synth4d_script.cc
  synth4d_sensor.cc)
target_include_directories(pn4d_datasets PUBLIC ${CMAKE_SOURCE_DIR})
# rosbag2's sqlite3 storage layout (datasets/rosbag2_sqlite.h): the SQLite C library.
find_package(SQLite3 REQUIRED)
target_link_libraries(pn4d_datasets PUBLIC pn4d_common pn4d_proto PRIVATE pn4d_hdf5 SQLite::SQLite3)
set_target_properties(pn4d_datasets PROPERTIES POSITION_INDEPENDENT_CODE ON)
