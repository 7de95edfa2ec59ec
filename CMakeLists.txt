cmake_minimum_required(VERSION 3.16)
project(keylift VERSION 0.1.0 LANGUAGES CXX)

# Tests and apps are off when keylift is pulled in as a subproject.
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(KEYLIFT_IS_TOP ON)
else()
  set(KEYLIFT_IS_TOP OFF)
endif()

option(BUILD_TESTING "Build the GoogleTest suite" ${KEYLIFT_IS_TOP})
option(KEYLIFT_BUILD_APPS "Build the keylift command-line tool" ${KEYLIFT_IS_TOP})
option(KEYLIFT_BUILD_BENCH "Build the benchmarks in bench/" ${KEYLIFT_IS_TOP})
option(KEYLIFT_WITH_NETWORK "Build the libtorch network module (needs libtorch-dev)" ON)
# libFuzzer harnesses in fuzz/ (clang; fuzz/run.sh configures and runs them).
option(KEYLIFT_BUILD_FUZZERS "Build the libFuzzer harnesses in fuzz/" OFF)
# Only keylift::solver (Eigen, Ceres, glog): for pose pipelines that need
# neither OpenCV nor assimp.
option(KEYLIFT_SOLVER_ONLY "Build only the solver library and its tests" OFF)
# The Python module `keylift` (python/): on by default, off with a message
# when pybind11, Python's headers or an interpreter with numpy are missing.
option(KEYLIFT_WITH_PYTHON "Build the Python module (pybind11, python3-dev, numpy)" ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

include(GNUInstallDirs)
include(cmake/KeyliftHelpers.cmake)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres 2.0 REQUIRED)
find_package(glog REQUIRED)

add_subdirectory(util)
add_subdirectory(solver)
if(NOT KEYLIFT_SOLVER_ONLY)
  add_subdirectory(inference)
  add_subdirectory(cad_models)
  add_subdirectory(kitti)
  add_subdirectory(labelling)
  add_subdirectory(synth)
  if(KEYLIFT_WITH_NETWORK)
    # At top level so that torch's imported targets are visible to apps/,
    # tests/ and bench/, which link keylift::network.
    find_package(Torch REQUIRED)
    add_subdirectory(network)
  endif()
  if(KEYLIFT_BUILD_APPS)
    add_subdirectory(apps)
  endif()
endif()
if(BUILD_TESTING)
  enable_testing()
endif()
if(KEYLIFT_WITH_PYTHON)
  # After the libraries (it binds those that were built) and before tests/.
  add_subdirectory(python)
endif()
if(BUILD_TESTING)
  add_subdirectory(tests)
endif()
if(KEYLIFT_BUILD_BENCH AND NOT KEYLIFT_SOLVER_ONLY)
  add_subdirectory(bench)
endif()
if(KEYLIFT_BUILD_FUZZERS AND NOT KEYLIFT_SOLVER_ONLY)
  add_subdirectory(fuzz)
endif()

# Install + export so that out-of-tree projects can find_package(keylift).
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/keyliftConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/keyliftConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/keylift)
write_basic_package_version_file(
  ${CMAKE_CURRENT_BINARY_DIR}/keyliftConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES
  ${CMAKE_CURRENT_BINARY_DIR}/keyliftConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/keyliftConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/keylift)
