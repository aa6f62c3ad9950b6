// SPDX-License-Identifier: Apache-2.0
/// @file curvature/util/math.h
/// @brief Small exact-enough combinatorics shared by the kernel analysis and the filter-design
/// solver (both expand polynomials in shifted local coordinates).
#pragma once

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

}  // namespace curvflow
