// SPDX-License-Identifier: Apache-2.0
/// @file experiments/common/isosurface_stats.h
/// @brief Statistics of a curvature measure over isosurfaces of a scalar volume (paper Sec. 7,
/// Fig. 11): surface area, area-weighted mean and 95th percentile of flowline curvature, and
/// the area fraction above a threshold, for many isovalues in ONE pass over the volume.
///
/// Method. Value and gradient are probed once per active voxel (they do not depend on the
/// isovalue). For an isovalue c the voxel's signed distance to the isosurface is estimated as
/// d = (f - c)/|g| (world units); voxels with |d| < eps form a shell (eps = shellVoxels times
/// the largest voxel edge, so anisotropic scans are covered along every axis). Each shell voxel
/// is projected onto the surface, x_s = x - d g/|g|, probed there with the Hessian, and weighted
/// by V_voxel delta_eps(d), delta_eps(d) = (1 + cos(pi d/eps))/(2 eps): since
/// delta(f - c)|grad f| = delta(d), the weights sum to the isosurface area.
/// Results do not depend on the thread count.
#pragma once

#include <openvdb/openvdb.h>

#include <string>
#include <vector>

#include "curvature/geometry.h"

namespace curvflow::experiments {

struct IsosurfaceStatsOptions {
    curvature::Inside inside = curvature::Inside::Higher;
    std::string filters = "bspline3";
    double shellVoxels = 1.5;
    double flowlineThreshold = 0.0;  ///< 1/world units; the "uncertain" part is above it
    double gradientThreshold = 1e-9;
};

struct IsosurfaceStats {
    double isovalue = 0.0;
    double area = 0.0;           ///< world units^2
    double flowlineMean = 0.0;   ///< area-weighted mean, 1/world
    double flowlineP95 = 0.0;    ///< area-weighted 95th percentile, 1/world
    double fractionAbove = 0.0;  ///< area fraction with flowline > threshold
    double meanCurvatureMean = 0.0;  ///< area-weighted mean of (k1 + k2)/2, 1/world
    std::size_t samples = 0;     ///< shell voxels
    std::size_t outsideBand = 0; ///< of which the probe footprint left the data
};

/// @brief One pass over `volume` for all `isovalues`. @throw ConfigError for bad options
std::vector<IsosurfaceStats> measureIsosurfaces(const openvdb::FloatGrid& volume,
                                                const std::vector<double>& isovalues,
                                                const IsosurfaceStatsOptions& options = {});

}  // namespace curvflow::experiments
