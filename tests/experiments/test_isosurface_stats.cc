// SPDX-License-Identifier: Apache-2.0
/// @file tests/experiments/test_isosurface_stats.cc
/// @brief Isosurface statistics on a radial field whose isosurfaces are spheres: areas and
/// mean curvatures are known exactly, and flowlines are straight (flowline curvature 0).
#include <gtest/gtest.h>

#include <cmath>

#include "experiments/common/isosurface_stats.h"

using namespace curvflow;
using namespace curvflow::experiments;

namespace {

/// f = 1 - |x - c| on an anisotropic grid (voxels h x h x 1.5h): higher inside, like a CT.
openvdb::FloatGrid::Ptr radialField(double h) {
    openvdb::initialize();
    auto grid = openvdb::FloatGrid::create(0.0f);
    grid->setTransform(openvdb::math::Transform::createLinearTransform(
        openvdb::math::Mat4d(h, 0.0, 0.0, 0.0, 0.0, h, 0.0, 0.0, 0.0, 0.0, 1.5 * h, 0.0, -1.0, -1.0, -1.0, 1.0)));
    const openvdb::Vec3d c(0.03, -0.02, 0.01);
    auto acc = grid->getAccessor();
    const int nx = static_cast<int>(2.0 / h), nz = static_cast<int>(2.0 / (1.5 * h));
    for (int i = 0; i <= nx; ++i)
        for (int j = 0; j <= nx; ++j)
            for (int k = 0; k <= nz; ++k) {
                const openvdb::Vec3d x = grid->indexToWorld(openvdb::Coord(i, j, k));
                acc.setValue(openvdb::Coord(i, j, k), static_cast<float>(1.0 - (x - c).length()));
            }
    return grid;
}

}  // namespace

TEST(IsosurfaceStats, SpheresOfARadialFieldHaveExactAreaAndCurvature) {
    const auto grid = radialField(0.04);
    const std::vector<double> iso = {0.3, 0.5, 0.6};  // radii 0.7, 0.5, 0.4
    IsosurfaceStatsOptions o;
    o.flowlineThreshold = 0.5;
    const auto stats = measureIsosurfaces(*grid, iso, o);
    ASSERT_EQ(stats.size(), 3u);
    for (const auto& s : stats) {
        const double r = 1.0 - s.isovalue;
        EXPECT_NEAR(s.area, 4 * M_PI * r * r, 0.03 * 4 * M_PI * r * r) << "iso " << s.isovalue;
        EXPECT_NEAR(s.meanCurvatureMean, 1.0 / r, 0.03 / r) << "iso " << s.isovalue;
        EXPECT_LT(s.flowlineMean, 0.05) << "straight flowlines";
        EXPECT_LT(s.fractionAbove, 0.01);
        EXPECT_LE(s.flowlineMean, s.flowlineP95 + 1e-12);
        EXPECT_GT(s.samples, 100u);
    }
}

TEST(IsosurfaceStats, AnIsovalueOutsideTheDataHasNoSurface) {
    const auto grid = radialField(0.08);
    const auto stats = measureIsosurfaces(*grid, {5.0});
    EXPECT_EQ(stats[0].samples, 0u);
    EXPECT_DOUBLE_EQ(stats[0].area, 0.0);
}
