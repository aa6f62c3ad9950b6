// SPDX-License-Identifier: Apache-2.0
/// @file levelset/surface_measures.h
/// @brief Area, enclosed volume and total-curvature energy of a narrow-band level set, as
/// band integrals with a smeared delta (width 1.5 voxels each side), so they cost what the
/// band costs. Sums are per leaf, added in leaf order: the result does not depend on threads.
#pragma once

#include <openvdb/openvdb.h>

#include <cstddef>

namespace curvflow::levelset {

struct SurfaceMeasures {
    double area = 0.0;       ///< integral of dA (world units^2)
    double volume = 0.0;     ///< enclosed volume, (1/3) integral of x.n dA (world units^3)
    double energy = 0.0;     ///< integral of kT^2 = k1^2 + k2^2 dA (dimensionless)
    double meanKappa = 0.0;  ///< area-weighted mean of kappa = k1 + k2 (1/world units)
    std::size_t bandVoxels = 0;
    std::size_t interfaceVoxels = 0;  ///< |phi| < dx
    bool finite = true;      ///< false when a band value is NaN/Inf (those voxels are skipped)
};

/// @brief Measure `phi` (a level set, negative inside). Curvatures from the central-difference
/// gradient g and Hessian H (the 19-point stencil): kappa = (|g|^2 tr H - g.H.g) / |g|^3,
/// K = g.adj(H).g / |g|^4, kT^2 = kappa^2 - 2 K (the same stencil and formulas as OpenVDB's
/// CurvatureStencil, read from the leaf buffers instead of through tree accessors).
/// The kernel runs in the instruction set simd::active() names (the same bits either way).
SurfaceMeasures measureSurface(const openvdb::FloatGrid& phi, bool threaded = true);

}  // namespace curvflow::levelset
