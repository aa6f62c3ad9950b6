// SPDX-License-Identifier: Apache-2.0
/// @file tests/render/render_scenes.h
/// @brief Analytic scenes for the render tests, generated in code (no stored data).
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/tools/SignedFloodFill.h>

#include <Eigen/Core>

#include <cmath>

namespace curvflow::render::test {

/// @brief A narrow band of f (world units) on voxels of size dx whose centres lie in
/// [-extent, extent]^3: voxels with |f| < halfWidthVoxels dx are active, the rest are
/// +-background by sign (signed flood fill), like an OpenVDB level set.
template <class F>
openvdb::FloatGrid::Ptr bandGrid(F f, double extent, double dx, double halfWidthVoxels) {
    const float bg = static_cast<float>(halfWidthVoxels * dx);
    auto grid = openvdb::FloatGrid::create(bg);
    grid->setTransform(openvdb::math::Transform::createLinearTransform(dx));
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    grid->setName("surface");
    auto acc = grid->getAccessor();
    const int n = static_cast<int>(std::ceil(extent / dx));
    for (int i = -n; i <= n; ++i) {
        for (int j = -n; j <= n; ++j) {
            for (int k = -n; k <= n; ++k) {
                const double v = f(Eigen::Vector3d(i * dx, j * dx, k * dx));
                if (std::abs(v) < bg) acc.setValue(openvdb::Coord(i, j, k), static_cast<float>(v));
            }
        }
    }
    openvdb::tools::signedFloodFill(grid->tree());
    return grid;
}

/// @brief (|x|^2 - R^2) / (2R): zero set exactly the sphere of radius R, reproduced exactly
/// by any filter that reproduces quadratics (Catmull-Rom), |g| = 1 on the sphere.
inline openvdb::FloatGrid::Ptr quadraticSphere(double R, double dx, double extent) {
    return bandGrid([R](const Eigen::Vector3d& x) { return (x.squaredNorm() - R * R) / (2 * R); },
                    extent, dx, 4.0);
}

/// @brief SDF of a torus around z: tube radius r at distance R from the axis.
inline double torusSdf(const Eigen::Vector3d& x, double R, double r) {
    const double q = std::hypot(x.x(), x.y()) - R;
    return std::hypot(q, x.z()) - r;
}

}  // namespace curvflow::render::test
