// SPDX-License-Identifier: Apache-2.0
/// @file tests/experiments/test_crease_network.cc
/// @brief The crease-network measure against shapes whose creases are known exactly.
#include <gtest/gtest.h>
#include <openvdb/tools/LevelSetPlatonic.h>
#include <openvdb/tools/LevelSetSphere.h>
#include <openvdb/tools/Composite.h>

#include <cmath>

#include "experiments/common/crease_network.h"
#include "levelset/scenes.h"

using namespace curvflow::experiments;

namespace {
struct OpenVdbInit {
    OpenVdbInit() { openvdb::initialize(); }
} init;
}  // namespace

TEST(CreaseNetwork, SphereHasNoCreaseAndTheRightArea) {
    const double r = 1.0, dx = 1.0 / 24;  // 24 voxels per radius: kT = sqrt(2)/24 per voxel
    auto phi = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        static_cast<float>(r), openvdb::Vec3f(0.1f, -0.2f, 0.05f), static_cast<float>(dx), 3.0f);
    const CreaseNetwork n = measureCreaseNetwork(*phi);
    EXPECT_EQ(n.components, 0);
    EXPECT_EQ(n.creaseVoxels, 0u);
    EXPECT_NEAR(n.area, 4 * M_PI * r * r, 0.02 * 4 * M_PI * r * r);
    EXPECT_NEAR(n.maxTotalPerVoxel, std::sqrt(2.0) * dx / r, 0.01);
}

TEST(CreaseNetwork, CubeEdgesFormOneNetworkOfSmallArea) {
    const double side = 2.0, dx = side / 40;
    auto phi = openvdb::tools::createLevelSetCube<openvdb::FloatGrid>(
        static_cast<float>(side), openvdb::Vec3f(0.0f), static_cast<float>(dx), 3.0f);
    const CreaseNetwork n = measureCreaseNetwork(*phi);
    // the 12 edges meet at the corners: one network; faces (kT = 0) are not in it
    EXPECT_EQ(n.components, 1);
    EXPECT_NEAR(n.area, 6 * side * side, 0.03 * 6 * side * side);
    // the crease band is a few voxels wide along 12 edges of length `side`:
    // fraction ~ 12 * side * (w dx) / (6 side^2) for a width w of 1..4 voxels
    const double perVoxelWidth = 12 * side * dx / (6 * side * side);
    EXPECT_GT(n.areaFraction, 1.0 * perVoxelWidth);
    EXPECT_LT(n.areaFraction, 4.0 * perVoxelWidth);
}

TEST(CreaseNetwork, TwoSeparateCubesAreTwoComponents) {
    const float dx = 0.05f;
    auto a = openvdb::tools::createLevelSetCube<openvdb::FloatGrid>(1.0f, openvdb::Vec3f(-1, 0, 0), dx, 3.0f);
    auto b = openvdb::tools::createLevelSetCube<openvdb::FloatGrid>(1.0f, openvdb::Vec3f(1, 0, 0), dx, 3.0f);
    openvdb::tools::csgUnion(*a, *b);
    EXPECT_EQ(measureCreaseNetwork(*a).components, 2);
}

TEST(CreaseNetwork, ThresholdAboveEveryCurvatureFindsNothing) {
    auto phi = openvdb::tools::createLevelSetCube<openvdb::FloatGrid>(2.0f, openvdb::Vec3f(0.0f), 0.05f, 3.0f);
    CreaseNetworkOptions o;
    o.thresholdPerVoxel = 10.0;
    const CreaseNetwork n = measureCreaseNetwork(*phi, o);
    EXPECT_EQ(n.components, 0);
    EXPECT_DOUBLE_EQ(n.areaFraction, 0.0);
}

TEST(CreaseNetwork, CleanCsgSceneHasItsFiveCreases) {
    // box-edge network (12 edges meeting at corners), two convex cylinder-cap rims and two
    // concave rims where the cylinder leaves the box: 5 separate creases, at two resolutions
    for (const char* spec : {"csg,voxels=48", "csg,voxels=96"}) {
        const CreaseNetwork n = measureCreaseNetwork(*curvflow::levelset::makeScene(spec));
        EXPECT_EQ(n.components, 5) << spec;
    }
}
