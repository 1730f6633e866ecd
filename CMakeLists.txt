cmake_minimum_required(VERSION 3.25)
project(pn4d VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(PN4D_WERROR "Treat warnings as errors" ON)
option(PN4D_NATIVE "Optimise for this machine's CPU (-march=native); off for portable images" ON)
option(PN4D_BUILD_TRAIN "Build the libtorch trainer" ON)
option(PN4D_BUILD_SERVICE "Build the DDS service and clients" ON)
option(PN4D_BUILD_TESTS "Build the tests and benchmarks (off: the container image)" ON)
option(PN4D_ENGINE_ONLY "Build only the engine, its tests and its benchmark (engine work)" OFF)
# Hostile-input checks (docs/design/hostile-input.md): PN4D_SANITIZE instruments
# everything (scripts/sanitize.sh: "address,undefined" or "thread");
# PN4D_FUZZ (clang) builds the libFuzzer harnesses of tests/fuzz instead of
# the tests, under ASan and UBSan (scripts/fuzz.sh).
set(PN4D_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address,undefined or thread")
option(PN4D_FUZZ "Build the libFuzzer harnesses (clang) instead of the tests" OFF)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")
add_compile_options(-Wall -Wextra)
if(PN4D_WERROR)
  add_compile_options(-Werror)
endif()
if(PN4D_NATIVE)
  add_compile_options(-march=native)
  # GCC 12 reports false "maybe-uninitialized" positives inside its own
  # AVX-512 intrinsic headers when Eigen inlines them (GCC bug 105593).
  add_compile_options(-Wno-maybe-uninitialized)
endif()

if(PN4D_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "PN4D_FUZZ needs clang (libFuzzer): CXX=clang++, or use scripts/fuzz.sh")
  endif()
  set(PN4D_SANITIZE "address,undefined")
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
if(PN4D_SANITIZE)
  # -O1 and line tables only: what the sanitizers need for reports with
  # file and line, at a fraction of an -O3 -g build's compile time.
  add_compile_options(-fsanitize=${PN4D_SANITIZE} -fno-omit-frame-pointer -O1 -g1)
  if(PN4D_SANITIZE MATCHES "thread" AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # GCC 12 warns (-Wtsan) that TSan does not model std::atomic_thread_fence,
    # which moodycamel's ConcurrentQueue (Debian's concurrentqueue-dev, the
    # label gate's queue) uses; -Werror would stop the build. What a fence
    # orders there is then invisible to TSan: a report through that queue's
    # internals is looked at against scripts/sanitizers/tsan.supp.
    add_compile_options(-Wno-tsan)
  endif()
  if(PN4D_SANITIZE MATCHES "undefined")
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
  add_link_options(-fsanitize=${PN4D_SANITIZE})
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED)
find_package(Protobuf REQUIRED)
find_package(Threads REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
if(PN4D_BUILD_TESTS OR PN4D_ENGINE_ONLY)
  find_package(GTest REQUIRED)
  find_package(benchmark REQUIRED)
endif()

include(GNUInstallDirs)
enable_testing()

add_subdirectory(idl)
add_subdirectory(common)
add_subdirectory(engine)
if(PN4D_ENGINE_ONLY)
  add_subdirectory(bench)
  add_subdirectory(tests)
  return()
endif()
add_subdirectory(datasets)
if(PN4D_BUILD_TRAIN)
  add_subdirectory(train)
endif()
if(PN4D_BUILD_SERVICE)
  add_subdirectory(wire)
  add_subdirectory(service)
  add_subdirectory(clients)
endif()
add_subdirectory(cli)
if(PN4D_BUILD_TESTS)
  add_subdirectory(bench)
  add_subdirectory(tests)
endif()

# `cmake --install build --prefix P`: the binaries in P/bin and the data files
# they look up (common/data_path.h) in P/share/pn4d: model presets, DDS
# profiles, the default service config and the shipped models.
install(DIRECTORY config/ DESTINATION ${CMAKE_INSTALL_DATADIR}/pn4d/config)
install(DIRECTORY models/ DESTINATION ${CMAKE_INSTALL_DATADIR}/pn4d/models FILES_MATCHING PATTERN "*.pn4d")
