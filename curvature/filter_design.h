// SPDX-License-Identifier: Apache-2.0
/// @file curvature/filter_design.h
/// @brief Filter design by linear constraints on the piecewise-polynomial coefficients
/// (Möller 1999; paper Sec. 4): given derivative order d, accuracy k-EF, continuity C^M,
/// support S and polynomial degree N, solve for a Kernel1D table.
///
/// Unknowns: the S*(N+1) coefficients c[p][i] of the table (Kernel1D layout). Equations:
///  - symmetry: k(-x) = (-1)^d k(x), i.e. P_{S-1-p}(1-u) = (-1)^d P_p(u);
///  - continuity C^M: derivatives 0..M of neighbouring pieces agree at every interior knot,
///    and vanish at both ends x = +-S/2 (where the kernel meets zero); none when M = -1;
///  - accuracy k-EF (Eq. 4): every coefficient (in t) of the error coefficients a_n(t) is
///    fixed: a_n == 0 for n < d, a_d == 1, a_n == 0 for d < n < d+k;
///  - interpolation (value filters on request): k(j) = delta_j at the integers.
///
/// The system is solved with an SVD (Eigen::JacobiSVD). When it is inconsistent the result
/// says so (status NoSolution, with a reason naming the constraint that cannot be met and
/// the nearest request that can). When it is underdetermined (infinitely many filters,
/// `freeParameters` > 0) the solver picks, by default, the filter of **least white-noise
/// gain**: the one minimising int k(x)^2 dx, which is the average over sample offsets of
/// sum_j w_j(t)^2, i.e. the variance a filter passes on from unit-variance i.i.d. noise in
/// the samples. This choice does not depend on how the table is parameterised and is unique
/// (int k^2 is positive definite on piecewise polynomials). It is computed from the SVD's
/// particular solution x0 and null space Z as the least-squares problem
/// min_z ||W (x0 + Z z)||, W the change to the orthonormal shifted-Legendre basis of each
/// piece (where the squared coefficient norm is int k^2 exactly). The alternative
/// `MinimumCoefficientNorm` returns the pseudo-inverse solution (least Euclidean norm of
/// the coefficient vector; basis-dependent, offered for comparison).
#pragma once

#include <string>
#include <string_view>

#include "curvature/kernel.h"

namespace curvflow::curvature {

/// @brief What a designed filter must satisfy.
struct FilterDesignSpec {
    /// How to choose among infinitely many solutions.
    enum class Choice { MinimumNoiseGain, MinimumCoefficientNorm };

    int derivative = 0;          ///< d: 0 value, 1 first, 2 second derivative, ...
    int continuity = 0;          ///< M of C^M; -1 for no continuity requirement
    int accuracy = 1;            ///< k of k-EF, >= 1
    int support = 4;             ///< S, even, 2..16
    int degree = 3;              ///< N, 0..15 (the probe accepts N <= 15, S <= 8); -1: the
                                 ///< lowest degree that admits a solution
    bool interpolating = false;  ///< value filters only: k(j) = delta_j
    Choice choice = Choice::MinimumNoiseGain;

    /// @brief "design:D,C,A,S[,N][,norm]" with D = 'n' for a non-interpolating value filter
    /// and 0 for an interpolating one (Teem's tmf convention), C = 'n' for M = -1, N omitted
    /// when degree is -1 (lowest feasible).
    std::string spec() const;
    /// @brief Parse the arguments after "design:" ("0,3,4,6,6"). @throw ConfigError
    static FilterDesignSpec parseArgs(std::string_view args);
};

enum class FilterDesignStatus {
    Ok,          ///< kernel holds a filter meeting every constraint to 1e-10
    NoSolution,  ///< the constraints are inconsistent: no such filter exists
    Invalid,     ///< the request itself is malformed (odd support, negative degree, ...)
};

/// @brief The solver's answer.
struct FilterDesignResult {
    FilterDesignStatus status = FilterDesignStatus::Invalid;
    std::string reason;       ///< why not Ok; empty when Ok
    Kernel1D kernel;          ///< the filter (named spec.spec()) when Ok
    int unknowns = 0;         ///< S * (N+1)
    int equations = 0;        ///< rows of the constraint system
    int rank = 0;             ///< its numerical rank
    int freeParameters = 0;   ///< unknowns - rank: 0 means the filter is unique
    double residual = 0.0;    ///< max |A c - b| of the returned table (rows scaled to unit max)
    double noiseGain = 0.0;   ///< int k(x)^2 dx of the returned filter

    bool ok() const { return status == FilterDesignStatus::Ok; }
};

/// @brief Set up and solve the constraint system. Never throws for NoSolution / Invalid.
FilterDesignResult designFilter(const FilterDesignSpec& spec);

/// @brief designFilter(), throwing ConfigError with the reason unless Ok.
Kernel1D designFilterOrThrow(const FilterDesignSpec& spec);

/// @brief max |A c - b| of the system that `spec` sets up (each row scaled so that its
/// largest entry is 1), for any table `k` of the same support and degree (the tests'
/// independent check that a filter meets its constraints).
double designResidual(const FilterDesignSpec& spec, const Kernel1D& k);

}  // namespace curvflow::curvature
