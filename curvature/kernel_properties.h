// SPDX-License-Identifier: Apache-2.0
/// @file curvature/kernel_properties.h
/// @brief Properties of a Kernel1D computed from its coefficient table (paper Sec. 4,
/// Möller et al. 1998): support, integral and moments, error coefficients a_n, accuracy
/// (k-EF), continuity (C^M), interpolation.
///
/// Everything here is polynomial arithmetic on the table, never sampling: a property holds
/// when every coefficient of the polynomial identity that expresses it vanishes to within
/// `tol` relative to the sum of the magnitudes of the terms that were added to form it
/// (so cancellation in wide, high-degree kernels does not cause false negatives).
///
/// Error coefficients (Möller et al. 1998, paper Eq. 4). Reconstructing f from unit samples
/// with filter w gives f_w(t) = sum_n a_n(t) f^(n)(t) with
///     a_n(t) = (1/n!) sum_k (k - t)^n w(t - k),
/// a polynomial in the fractional offset t in [0, 1) (on piece p, t - k = u - S/2 + p).
/// A d-derivative filter is k-EF when a_n == 0 for n < d, a_d == 1 and a_n == 0 for
/// d < n < d + k, identically in t: it then returns the exact d-th derivative of every
/// polynomial of degree below d + k.
#pragma once

#include <string>
#include <vector>

#include "curvature/kernel.h"

namespace curvflow::curvature {

/// @brief Default relative tolerance of the property checks.
constexpr double kKernelPropertyTol = 1e-12;

/// @brief What the table says about a filter.
struct KernelProperties {
    int support = 0;           ///< declared S (number of unit pieces)
    int effectiveSupport = 0;  ///< smallest even S' <= S whose outer pieces are not all zero
    int degree = 0;            ///< declared polynomial degree
    int effectiveDegree = 0;   ///< highest power with a non-zero coefficient
    int derivativeOrder = 0;   ///< d, as declared by the kernel
    int accuracy = 0;          ///< k of k-EF (0: not a d-derivative filter at all)
    int continuity = -1;       ///< M of C^M (-1: the kernel itself jumps somewhere)
    bool symmetric = false;    ///< k(-x) = (-1)^d k(x)
    bool interpolating = false;///< d == 0 and k(j) = delta_j at the integers
    double integral = 0.0;     ///< int k(x) dx
    double moment = 0.0;       ///< int x^d k(x) dx (= (-1)^d d! for a d-derivative filter)
    /// max over t in [0,1] of |a_{d+k}(t)|: the first error coefficient that is not zero
    /// (the leading error term multiplies f^(d+k)); sampled at 1001 points of t.
    double leadingError = 0.0;
    /// true when a_{d+k}(t) does not depend on t
    bool leadingErrorConstant = false;

    /// @brief "2-D, C1, 3-EF, S=6, degree 3" (Möller's notation, as in paper Fig. 3).
    std::string describe() const;
};

/// @brief All properties at once.
KernelProperties computeProperties(const Kernel1D& k, double tol = kKernelPropertyTol);

/// @brief int x^n k(x) dx, exact on the table.
double kernelMoment(const Kernel1D& k, int n);
/// @brief int k(x) dx.
inline double kernelIntegral(const Kernel1D& k) { return kernelMoment(k, 0); }

/// @brief The error coefficient a_n(t) as polynomial coefficients in t (lowest power first,
/// degree <= degree()+n), t in [0, 1). @param[out] absTerms optional: the same sums taken
/// over the magnitudes of the terms (the scale a cancellation tolerance refers to)
std::vector<double> errorCoefficient(const Kernel1D& k, int n,
                                     std::vector<double>* absTerms = nullptr);

/// @brief k of k-EF for the kernel's own derivative order d (0 if a_n != 0 for some
/// n < d or a_d != 1). Counted up to d + maxOrder.
int accuracyOrder(const Kernel1D& k, double tol = kKernelPropertyTol, int maxOrder = 16);
/// @brief M of C^M: the largest M such that derivatives 0..M agree at every knot, the two
/// ends included (where the kernel meets zero). -1 when the kernel itself is discontinuous.
int continuityOrder(const Kernel1D& k, double tol = kKernelPropertyTol);
/// @brief k(-x) == (-1)^d k(x) on the table.
bool isSymmetric(const Kernel1D& k, double tol = kKernelPropertyTol);
/// @brief d == 0, k(0) == 1 and k(j) == 0 at every other integer.
bool isInterpolating(const Kernel1D& k, double tol = kKernelPropertyTol);

}  // namespace curvflow::curvature
