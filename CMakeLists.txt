# SPDX-License-Identifier: Apache-2.0
# curvflow: curvature-driven level-set smoothing with an embedded curvature raycaster.
cmake_minimum_required(VERSION 3.18)
project(curvflow VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
option(CURVFLOW_NATIVE "Tune for this CPU (-march=native); off for portable binaries" OFF)
option(CURVFLOW_SANITIZE "Build with AddressSanitizer + UBSan" OFF)

set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")
# -Wno-psabi: lane vectors (curvature/util/lanes.h) only pass between always-inlined functions
# of one instantiation, so the ABI note GCC gives for 32-byte vectors never applies.
add_compile_options(-Wall -Wextra -Wpedantic -Wno-deprecated-declarations -Wno-psabi)
if(CURVFLOW_NATIVE)
  add_compile_options(-march=native)
endif()
if(CURVFLOW_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# ---- dependencies (Debian packages; scripts/install-deps installs them) ----
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB /usr/lib/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
find_package(TBB REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Imath REQUIRED)
find_package(OpenEXR REQUIRED)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark QUIET)

# Version and build facts baked into --version and manifests. The git revision is re-read at
# every build (scripts/git-revision.cmake rewrites its header only when it changed).
configure_file(curvature/util/version.h.in ${CMAKE_BINARY_DIR}/generated/curvflow_version.h @ONLY)
add_custom_target(curvflow_git_revision
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR}
          -DOUT=${CMAKE_BINARY_DIR}/generated/curvflow_git_revision.h
          -P ${CMAKE_SOURCE_DIR}/scripts/git-revision.cmake
  BYPRODUCTS ${CMAKE_BINARY_DIR}/generated/curvflow_git_revision.h
  COMMENT "" VERBATIM)

# ---- libraries: dependencies point one way (curvature <- levelset, render <- experiments) ----
file(GLOB CURVATURE_SOURCES CONFIGURE_DEPENDS curvature/*.cc curvature/util/*.cc)
add_library(curvflow_curvature STATIC ${CURVATURE_SOURCES})
target_include_directories(curvflow_curvature PUBLIC ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/generated)
target_link_libraries(curvflow_curvature PUBLIC OpenVDB::openvdb TBB::tbb Eigen3::Eigen Imath::Imath
  PRIVATE ZLIB::ZLIB)
# Sources whose kernels are written once over lanes (curvature/util/lanes.h) and instantiated
# plainly and for AVX2. Their two instantiations give the same bits only when the compiler
# fuses no multiply-add in one and not the other (-ffp-contract=off; -DCURVFLOW_NATIVE=ON would
# otherwise allow it); -fno-math-errno lets the per-lane square roots vectorize (the values are
# the same: sqrt is correctly rounded either way). lanes.h refuses to compile without
# CURVFLOW_EXACT_FP, so a kernel source cannot miss this list.
function(curvflow_exact_fp)
  set_source_files_properties(${ARGN} PROPERTIES
    COMPILE_OPTIONS "-fno-math-errno;-ffp-contract=off"
    COMPILE_DEFINITIONS "CURVFLOW_EXACT_FP=1")
endfunction()
curvflow_exact_fp(curvature/measure.cc curvature/probe.cc curvature/probe_fetch.cc
  levelset/surface_measures.cc levelset/narrow_band.cc levelset/normal_diffusion_flow.cc
  levelset/normal_diffusion_kernels.cc)

# A module still without sources compiles one empty file, so the target graph stays whole.
file(WRITE ${CMAKE_BINARY_DIR}/generated/empty_module.cc "")
file(GLOB LEVELSET_SOURCES CONFIGURE_DEPENDS levelset/*.cc)
if(NOT LEVELSET_SOURCES)
  set(LEVELSET_SOURCES ${CMAKE_BINARY_DIR}/generated/empty_module.cc)
endif()
add_library(curvflow_levelset STATIC ${LEVELSET_SOURCES})
target_link_libraries(curvflow_levelset PUBLIC curvflow_curvature)

file(GLOB RENDER_SOURCES CONFIGURE_DEPENDS render/*.cc)
if(NOT RENDER_SOURCES)
  set(RENDER_SOURCES ${CMAKE_BINARY_DIR}/generated/empty_module.cc)
endif()
add_library(curvflow_render STATIC ${RENDER_SOURCES})
target_link_libraries(curvflow_render PUBLIC curvflow_curvature PRIVATE OpenEXR::OpenEXR PNG::PNG
  nlohmann_json::nlohmann_json)

# ---- experiments: the only code that sees all three ----
file(GLOB EXPERIMENTS_SOURCES CONFIGURE_DEPENDS experiments/common/*.cc experiments/cli/*.cc)
add_library(curvflow_experiments STATIC ${EXPERIMENTS_SOURCES})
target_link_libraries(curvflow_experiments PUBLIC curvflow_levelset curvflow_render
  nlohmann_json::nlohmann_json CLI11::CLI11)
add_dependencies(curvflow_experiments curvflow_git_revision)
target_compile_definitions(curvflow_experiments PRIVATE CURVFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_executable(curvflow experiments/main.cc)
target_link_libraries(curvflow PRIVATE curvflow_experiments)

# ---- ITK 5.2 (benchmark only): `curvflow-itk-smooth` races ITK's fourth-order level-set
# filters in `curvflow bench smooth`. Built only when ITK is found (`scripts/install-deps
# --anchors`); no curvflow library ever links or includes ITK.
option(CURVFLOW_ITK "Build the ITK benchmark executable curvflow-itk-smooth when ITK 5.2 is found" ON)
if(CURVFLOW_ITK)
  enable_language(C)  # ITK's config looks for HDF5, whose find module needs C
  find_package(ITK 5.2 QUIET CONFIG COMPONENTS ITKCommon ITKLevelSets ITKIOImageBase ITKIONRRD)
  if(ITK_FOUND)
    add_executable(curvflow-itk-smooth bench/itk/itk_smooth.cc)
    target_link_libraries(curvflow-itk-smooth PRIVATE ${ITK_LIBRARIES})
    target_include_directories(curvflow-itk-smooth PRIVATE ${ITK_INCLUDE_DIRS})
    # ITK's headers trip the project's -Wpedantic/-Wextra; they are not ours to fix.
    target_compile_options(curvflow-itk-smooth PRIVATE -w)
    message(STATUS "ITK ${ITK_VERSION} found: building curvflow-itk-smooth")
  else()
    message(STATUS "ITK 5.2 not found: curvflow-itk-smooth not built (bench smooth says so)")
  endif()
endif()

# ---- tests ----
enable_testing()
add_subdirectory(tests)

# ---- fuzzing (scripts/fuzz): libFuzzer targets for the file readers; clang only ----
option(CURVFLOW_FUZZ "Build the libFuzzer targets in fuzz/ (needs clang)" OFF)
if(CURVFLOW_FUZZ)
  add_subdirectory(fuzz)
endif()
