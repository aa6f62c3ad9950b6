// SPDX-License-Identifier: Apache-2.0
/// @file curvature/util/math.h
/// @brief Small exact-enough combinatorics shared by the kernel analysis and the filter-design
/// solver (both expand polynomials in shifted local coordinates), and an inlined floor.
#pragma once

#include <cstdint>

namespace curvflow {

/// @brief The binomial coefficient C(n, j), as a double (exact for the small n used here).
inline double binomial(int n, int j) {
    double b = 1.0;
    for (int i = 0; i < j; ++i) b = b * (n - i) / (i + 1);
    return b;
}

/// @brief n!, as a double.
inline double factorial(int n) {
    double f = 1.0;
    for (int i = 2; i <= n; ++i) f *= i;
    return f;
}

/// @brief The number of set bits of x, inlined. (The portable x86-64 build has no POPCNT
/// instruction, so __builtin_popcountll is a call into libgcc's table code; the level-set band
/// build takes six per voxel.)
inline int popcount64(std::uint64_t x) {
#if defined(__POPCNT__)
    return __builtin_popcountll(x);
#else
    x = x - ((x >> 1) & 0x5555555555555555ull);
    x = (x & 0x3333333333333333ull) + ((x >> 2) & 0x3333333333333333ull);
    x = (x + (x >> 4)) & 0x0f0f0f0f0f0f0f0full;
    return int((x * 0x0101010101010101ull) >> 56);
#endif
}

/// @brief floor(x) as an integer, for |x| < 2^62: exact, and inlined. (The portable x86-64
/// build has no SSE4.1 round instruction, so std::floor is a library call; the probe takes
/// three per sample.)
inline std::int64_t floorToInt(double x) {
    const std::int64_t t = static_cast<std::int64_t>(x);  // truncates toward zero
    return t - static_cast<std::int64_t>(x < static_cast<double>(t));
}

}  // namespace curvflow
