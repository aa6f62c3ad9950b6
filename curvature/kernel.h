// SPDX-License-Identifier: Apache-2.0
/// @file curvature/kernel.h
/// @brief 1D piecewise-polynomial reconstruction filters as coefficient tables, and filter sets
/// (value, first, second derivative) for separable 3D convolution (paper Sec. 4).
///
/// A Kernel1D of support S (even) is S polynomials, one per unit interval: piece p covers
/// x in [-S/2 + p, -S/2 + p + 1) and is evaluated in the local coordinate u = x - (-S/2 + p)
/// in [0, 1). Because every piece is a polynomial in the same local coordinate, the S weights
/// at fractional offset t, w_j(t) = k(t - j) for j = -S/2+1 .. S/2, are S Horner evaluations
/// at u = t. The derivative is the table differentiated exactly; support, integral, error
/// coefficients, accuracy (k-EF) and continuity (C^M) are computed from it
/// (curvature/kernel_properties.h).
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace curvflow::curvature {

/// @brief A 1D piecewise-polynomial filter, or one of its derivatives.
class Kernel1D {
public:
    Kernel1D() = default;
    /// @brief From a coefficient table: `coef[p * (degree+1) + i]` multiplies u^i on piece p.
    /// @param support S, even and >= 2
    /// @param derivativeOrder the order of derivative this filter measures (0, 1, 2, ...)
    /// @param name the spec reported by spec(); empty means "write the table out"
    /// @throw ConfigError when the table's size does not match S * (degree+1)
    Kernel1D(int support, int degree, std::vector<double> coef, int derivativeOrder,
             std::string name = {});

    /// @brief Parse a spec: a named kernel (tent, bspline3, bspline5, ctmr, c4hexic,
    /// "bc:B,C", "tmf:D,C,A[,a]", "design:D,C,A,S,N" solved by curvature/filter_design.h),
    /// optionally differentiated with ":d1" / ":d2" ("bspline3:d2"; refused for a kernel that
    /// is discontinuous, whose table derivative would miss the jumps), a Teem name (bspln3,
    /// ctmrd, c4hexicdd, ...), or a raw table ("poly:S,deg,derivOrder:c0 c1 ..."). Numbers
    /// may be fractions ("bc:1/3,1/3"). See docs/curvature.md.
    /// @throw ConfigError naming the spec and the known names
    static Kernel1D fromSpec(std::string_view spec);
    /// @brief fromSpec(k.spec()) == k.
    std::string spec() const;

    int support() const { return mSupport; }            ///< S, even
    int degree() const { return mDegree; }              ///< polynomial degree of each piece
    int derivativeOrder() const { return mDerivative; } ///< d: 0 value, 1 first, 2 second
    const std::vector<double>& coefficients() const { return mCoef; }

    /// @brief k(x); exactly 0 outside [-S/2, S/2).
    double operator()(double x) const;
    /// @brief The S weights w_j(t) = k(t - j), j = -S/2+1 .. S/2, at t in [0, 1).
    /// @param[out] w array of support() doubles
    void weights(double t, double* w) const;
    /// @brief Weights for a wider support Swide >= S (even): zero-padded symmetrically.
    void weightsPadded(int supportWide, double t, double* w) const;
    /// @brief Exact derivative: the table differentiated, derivativeOrder()+1, name + ":d".
    Kernel1D derivative() const;

    bool operator==(const Kernel1D& o) const;
    bool operator!=(const Kernel1D& o) const { return !(*this == o); }

private:
    int mSupport = 0, mDegree = 0, mDerivative = 0;
    std::vector<double> mCoef;  // mSupport x (mDegree+1), row-major
    std::string mName;          // spec of a named kernel (with its :dN suffix); empty: raw table
};

/// @brief Filters for values, first and second derivatives (Teem's "3-pack"). A mixed partial
/// d2f/dxdy uses d1 on x and y and value on z.
struct FilterSet {
    Kernel1D value, d1, d2;

    /// @brief A named set (`bspline3`, `bspline5`, `catmull-rom`, `ctmr-bspline3` = paper
    /// Fig. 3(d), `c4hexic`, `moller8` = Fig. 3(b): tmf:0,3,4/tmf:1,3,4/tmf:2,3,4, `moller4` =
    /// Fig. 3(c): tmf:0,3,3/tmf:1,2,2/tmf:2,0,2) or a custom
    /// triple of kernel specs separated by '/': "ctmr/bspline3:d1/bspline3:d2". A '/' inside a
    /// fraction ("bc:1/3,1/3/bc:1/3,1/3:d1/bc:1/3,1/3:d2") is not a separator: a separator is
    /// followed by a letter.
    /// @throw ConfigError
    static FilterSet fromSpec(std::string_view spec);
    std::string spec() const;  ///< "v/d1/d2" of kernel specs; fromSpec(spec()) reproduces it
    /// @brief Largest support of the three (the probe's S).
    int support() const;
    /// @brief Voxels needed on each side of a probe point: support()/2.
    int radius() const { return support() / 2; }
    bool operator==(const FilterSet& o) const {
        return value == o.value && d1 == o.d1 && d2 == o.d2;
    }
};

/// @brief The names of the built-in filter sets.
std::vector<std::string> namedFilterSets();
/// @brief Every kernel spec that exists (named kernels with their derivatives, the tmf family,
/// the moller8 set). Property tests iterate over this.
std::vector<std::string> registeredKernelSpecs();

/// @brief The spec Teem's nrrdKernelParse takes for the same kernel (for `teem-gprobe -k00`
/// and friends): "bspln3", "ctmrdd", "c4hexicd", "cubic:0.5,0.25", "tmf:1,3,4", ...; numbers
/// in decimal (Teem reads no fractions). Empty when Teem has no equivalent.
std::string teemKernelSpec(const Kernel1D& k);

}  // namespace curvflow::curvature
