# SPDX-License-Identifier: Apache-2.0
# One test binary per module, mirroring the source tree: tests/<module>/test_*.cc.
# Each gtest case is registered with CTest (gtest_discover_tests), so `ctest -R Name` works.
include(GoogleTest)

file(GLOB TEST_SUPPORT_SOURCES CONFIGURE_DEPENDS support/*.cc)
add_library(curvflow_test_support STATIC main.cc ${TEST_SUPPORT_SOURCES})
target_link_libraries(curvflow_test_support PUBLIC curvflow_curvature GTest::gtest)
target_include_directories(curvflow_test_support PUBLIC ${CMAKE_SOURCE_DIR})
target_compile_definitions(curvflow_test_support PUBLIC
  CURVFLOW_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
  CURVFLOW_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

function(curvflow_module_tests module)
  file(GLOB sources CONFIGURE_DEPENDS ${module}/test_*.cc)
  if(NOT sources)
    return()
  endif()
  set(target curvflow_${module}_tests)
  add_executable(${target} ${sources})
  target_link_libraries(${target} PRIVATE curvflow_test_support ${ARGN})
  gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

curvflow_module_tests(curvature curvflow_curvature)
curvflow_module_tests(levelset curvflow_levelset)
curvflow_module_tests(render curvflow_render)
curvflow_module_tests(experiments curvflow_experiments)
# The experiments tests run the built `curvflow` program end to end.
if(TARGET curvflow_experiments_tests)
  add_dependencies(curvflow_experiments_tests curvflow)
endif()
# The ITK race of `curvflow bench smooth` (tests/itk/): its own binary, registered only when
# ITK was found and curvflow-itk-smooth is built (no ITK: no such test, rather than a skip).
if(TARGET curvflow-itk-smooth)
  curvflow_module_tests(itk curvflow_experiments nlohmann_json::nlohmann_json)
  if(TARGET curvflow_itk_tests)
    add_dependencies(curvflow_itk_tests curvflow curvflow-itk-smooth)
  endif()
endif()
