// SPDX-License-Identifier: Apache-2.0
/// @file tests/render/test_camera.cc
/// @brief Perspective and orthographic camera rays against their geometric definitions.
#include <gtest/gtest.h>

#include <cmath>

#include "curvature/util/error.h"
#include "render/camera.h"

namespace curvflow::render {
namespace {

TEST(Camera, PerspectiveCentreAndEdgeRaysMatchTheFieldOfView) {
    const Eigen::Vector3d eye(1, 2, 3), target(-1, 0.5, 0);
    const Camera c = Camera::perspective(eye, target, {0, 1, 0}, 50.0, {64, 48});
    const Eigen::Vector3d fwd = (target - eye).normalized();
    const Ray centre = c.generateRay({32.0, 24.0});
    EXPECT_LT((centre.dir - fwd).norm(), 1e-12);
    EXPECT_LT((centre.origin - eye).norm(), 1e-12);
    // Top edge centre: half the vertical field of view away from the forward axis.
    const Ray top = c.generateRay({32.0, 0.0});
    EXPECT_NEAR(std::acos(top.dir.dot(fwd)) * 180.0 / M_PI, 25.0, 1e-9);
    // Its tilt is towards +up (camera y).
    EXPECT_GT(top.dir.dot(c.worldFromCamera().linear().col(1)), 0.0);
    // Right edge: horizontal half angle follows the aspect ratio.
    const Ray right = c.generateRay({64.0, 24.0});
    EXPECT_NEAR(std::tan(std::acos(right.dir.dot(fwd))), std::tan(25.0 * M_PI / 180) * 64 / 48,
                1e-9);
    EXPECT_GT(right.dir.dot(c.worldFromCamera().linear().col(0)), 0.0);
    for (int y = 0; y < 48; y += 7) {
        for (int x = 0; x < 64; x += 9) EXPECT_NEAR(c.pixelRay(x, y).dir.norm(), 1.0, 1e-12);
    }
}

TEST(Camera, OrthographicRaysAreParallelAndSpanTheWidth) {
    const Eigen::Vector3d eye(0, 0, 10), target(0, 0, 0);
    const Camera c = Camera::orthographic(eye, target, {0, 1, 0}, 4.0, {100, 50});
    for (int y = 0; y < 50; y += 5) {
        for (int x = 0; x < 100; x += 5) {
            const Ray r = c.pixelRay(x, y);
            EXPECT_LT((r.dir - Eigen::Vector3d(0, 0, -1)).norm(), 1e-12);
            EXPECT_NEAR(r.origin.z(), 10.0, 1e-12);
            // Pixel centres: x from -2 + 0.02 to 2 - 0.02, y from +1 - 0.02 down.
            EXPECT_NEAR(r.origin.x(), -2.0 + 4.0 * (x + 0.5) / 100, 1e-12);
            EXPECT_NEAR(r.origin.y(), 1.0 - 2.0 * (y + 0.5) / 50, 1e-12);
        }
    }
    EXPECT_EQ(c.projection(), Projection::Orthographic);
}

TEST(Camera, DegenerateFramesThrow) {
    EXPECT_THROW(Camera::perspective({0, 0, 0}, {0, 0, 0}, {0, 1, 0}, 40, {8, 8}), ConfigError);
    EXPECT_THROW(Camera::perspective({0, 0, 1}, {0, 0, 0}, {0, 0, 1}, 40, {8, 8}), ConfigError);
    EXPECT_THROW(Camera::perspective({0, 0, 1}, {0, 0, 0}, {0, 1, 0}, 180, {8, 8}), ConfigError);
    EXPECT_THROW(Camera::orthographic({0, 0, 1}, {0, 0, 0}, {0, 1, 0}, 0.0, {8, 8}), ConfigError);
    EXPECT_THROW(Camera::orthographic({0, 0, 1}, {0, 0, 0}, {0, 1, 0}, 1.0, {0, 8}), ConfigError);
}

}  // namespace
}  // namespace curvflow::render
