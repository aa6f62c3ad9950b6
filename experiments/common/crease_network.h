// SPDX-License-Identifier: Apache-2.0
/// @file experiments/common/crease_network.h
/// @brief The crease network of a level set, measured (paper Sec. 6, Fig. 10): the part of
/// the surface where total curvature kT = sqrt(k1^2 + k2^2) exceeds a threshold, its area
/// fraction, and its number of connected components.
///
/// Method. The surface is represented by the band voxels within a shell |phi| < eps around
/// the zero level set (eps = shellVoxels * dx). Each shell voxel is projected onto the surface,
/// x_s = x - phi g/|g|, and probed there (value, gradient, Hessian) with the given filter set;
/// its kT, in 1/voxel, is kT_world * dx. Its area weight is the smeared delta
/// w = dx^3 |g| delta_eps(phi), delta_eps(phi) = (1 + cos(pi phi / eps)) / (2 eps), whose sum
/// converges to the surface area. Crease voxels (kT > threshold) are grouped by 26-connectivity;
/// components with fewer than minComponentVoxels voxels are not counted (single-voxel flicker).
/// Because the shell is about 2 eps thick, creases closer than that count as one.
/// Results do not depend on the thread count.
#pragma once

#include <openvdb/openvdb.h>

#include <cstddef>
#include <string>
#include <vector>

namespace curvflow::experiments {

struct CreaseNetworkOptions {
    double thresholdPerVoxel = 0.25;   ///< kT threshold, 1/voxel (kT * dx)
    double shellVoxels = 1.5;          ///< eps of the shell and of the smeared delta, voxels
    std::size_t minComponentVoxels = 4;
    std::string filters = "bspline3";  ///< filter set spec used to probe phi
};

struct CreaseNetwork {
    double area = 0.0;                 ///< surface area (world units^2), smeared-delta estimate
    double creaseArea = 0.0;           ///< of which kT > threshold
    double areaFraction = 0.0;         ///< creaseArea / area
    int components = 0;                ///< connected crease regions with >= minComponentVoxels
    std::size_t shellVoxels = 0;       ///< voxels probed
    std::size_t creaseVoxels = 0;      ///< of which above threshold
    double maxTotalPerVoxel = 0.0;     ///< the largest kT seen, 1/voxel
    std::vector<std::size_t> componentSizes;  ///< voxels per counted component, largest first
};

/// @brief Measure the crease network of `phi` (a narrow-band SDF, negative inside).
/// @throw ConfigError for a grid that is not a uniform-voxel level set, or bad options
CreaseNetwork measureCreaseNetwork(const openvdb::FloatGrid& phi,
                                   const CreaseNetworkOptions& options = {});

}  // namespace curvflow::experiments
