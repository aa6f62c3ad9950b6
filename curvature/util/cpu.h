// SPDX-License-Identifier: Apache-2.0
/// @file curvature/util/cpu.h
/// @brief Run-time CPU feature checks for the kernels that have an AVX2 path (the probe's
/// contraction, the level-set normal diffusion). The build stays portable: those kernels are
/// compiled with a function-level target attribute and chosen here once per process.
#pragma once

#include <cstdlib>
#include <string_view>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define CURVFLOW_X86 1
#else
#define CURVFLOW_X86 0
#endif

namespace curvflow {

/// @brief true when the CPU has AVX2 and FMA and the environment variable CURVFLOW_NO_AVX2 is
/// unset, empty or "0" (the switch benchmarks use to A/B the scalar paths).
inline bool cpuHasAvx2Fma() {
#if CURVFLOW_X86
    static const bool has = [] {
        const char* off = std::getenv("CURVFLOW_NO_AVX2");
        if (off && *off && std::string_view(off) != "0") return false;
        __builtin_cpu_init();
        return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    }();
    return has;
#else
    return false;
#endif
}

}  // namespace curvflow
