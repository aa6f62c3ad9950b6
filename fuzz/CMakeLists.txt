# SPDX-License-Identifier: Apache-2.0
# libFuzzer targets for every reader of untrusted bytes (scripts/fuzz builds and runs them).
# Configure with clang and -DCURVFLOW_FUZZ=ON; the libraries they link are instrumented too.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "CURVFLOW_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
endif()
set(CURVFLOW_FUZZ_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer -g)
foreach(lib curvflow_curvature curvflow_levelset curvflow_render)
  target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link ${CURVFLOW_FUZZ_FLAGS})
endforeach()

function(curvflow_fuzzer name)
  add_executable(fuzz_${name} fuzz_${name}.cc)
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer ${CURVFLOW_FUZZ_FLAGS})
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer ${CURVFLOW_FUZZ_FLAGS})
  target_link_libraries(fuzz_${name} PRIVATE ${ARGN})
endfunction()

curvflow_fuzzer(nrrd curvflow_curvature)
curvflow_fuzzer(nifti curvflow_curvature)
curvflow_fuzzer(inr curvflow_curvature)
curvflow_fuzzer(mesh curvflow_levelset)
curvflow_fuzzer(transfer curvflow_render)
