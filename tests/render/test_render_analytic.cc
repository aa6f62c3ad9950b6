// SPDX-License-Identifier: Apache-2.0
/// @file tests/render/test_render_analytic.cc
/// @brief Surface and volume renders of analytic scenes against their exact answers.
#include <gtest/gtest.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "render/image_io.h"
#include "render/render.h"
#include "tests/render/render_scenes.h"

namespace curvflow::render {
namespace {

using curvature::FilterSet;

/// Where to leave images for a human to look at (CURVFLOW_TEST_IMAGES), else nowhere.
void maybeSave(const Image& img, const std::string& name) {
    if (const char* dir = std::getenv("CURVFLOW_TEST_IMAGES")) {
        writePng(std::filesystem::path(dir) / (name + ".png"), img);
    }
}

RenderSettings orthoSettings(double width, int pixels) {
    RenderSettings s;
    s.camera = Camera::orthographic({0, 0, 5}, {0, 0, 0}, {0, 1, 0}, width, {pixels, pixels});
    return s;
}

// Quadratic field with Catmull-Rom: the reconstructed zero set is exactly a sphere, so the
// depth, curvature and silhouette are exact up to the refinement tolerance and rounding.
TEST(RenderSurface, QuadraticSphereDepthCurvatureAndSilhouetteAreExact) {
    const double R = 1.0, dx = 0.05;
    auto grid = test::quadraticSphere(R, dx, 1.4);
    RenderSettings s = orthoSettings(2.8, 96);
    s.filters = FilterSet::fromSpec("catmull-rom");
    s.aovs = {"depth", "k1", "k2", "total", "mean"};
    s.transfer = TransferFunction::colorBy(curvature::Measure::Total, 0.0, 2.0);
    RenderStats stats;
    const Image img = render(*grid, s, &stats);
    maybeSave(img, "quadratic_sphere_total");
    const auto& A = img.channel("A");
    const auto& depth = img.channel("depth");
    const auto& k1 = img.channel("k1");
    const auto& k2 = img.channel("k2");
    const auto& total = img.channel("total");
    int hits = 0, expectedHits = 0, annulus = 0;
    double maxDepthErrVoxels = 0.0, maxK = 0.0;
    const double step = s.stepVoxels * dx;
    for (int y = 0; y < 96; ++y) {
        for (int x = 0; x < 96; ++x) {
            const Ray ray = s.camera.pixelRay(x, y);
            const double d2 = ray.origin.x() * ray.origin.x() + ray.origin.y() * ray.origin.y();
            const bool inside = d2 < R * R;
            expectedHits += inside;
            // Rays whose chord is shorter than a step may miss: count them as tolerance.
            const bool grazing = std::abs(std::sqrt(d2) - R) < step;
            annulus += grazing;
            const int i = y * 96 + x;
            if (A[i] > 0.0f) {
                ++hits;
                if (!inside && !grazing) ADD_FAILURE() << "hit outside the disc at " << x << "," << y;
                if (grazing) continue;
                const double tExact = 5.0 - std::sqrt(R * R - d2);
                maxDepthErrVoxels = std::max(maxDepthErrVoxels, std::abs(depth[i] - tExact) / dx);
                maxK = std::max({maxK, std::abs(k1[i] - 1.0 / R), std::abs(k2[i] - 1.0 / R)});
                EXPECT_NEAR(total[i], std::sqrt(2.0) / R, 1e-3);
            } else if (inside && !grazing) {
                ADD_FAILURE() << "missed a ray inside the disc at " << x << "," << y;
            }
        }
    }
    EXPECT_LE(std::abs(hits - expectedHits), annulus);
    EXPECT_LT(maxDepthErrVoxels, 1e-3);
    EXPECT_LT(maxK, 1e-3);
    EXPECT_EQ(stats.hits, static_cast<std::uint64_t>(hits));
    EXPECT_GT(stats.lengthSkippedWorld, 0.0);
    std::printf("quadratic sphere: %d hits, max depth error %.2e voxels, max |k - 1/R| %.2e, "
                "%llu samples, %llu refine probes\n",
                hits, maxDepthErrVoxels, maxK, (unsigned long long)stats.samples,
                (unsigned long long)stats.refineProbes);
}

// An OpenVDB level-set sphere (true SDF samples) with B-spline filters: k1 = k2 = 1/r and
// total = sqrt(2)/r at every hit pixel, to the filter's O(dx^2) accuracy.
TEST(RenderSurface, LevelSetSphereCurvatureAovs) {
    const double r = 1.0, dx = 0.05;
    auto grid = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        float(r), openvdb::Vec3f(0, 0, 0), float(dx), 4.0f);
    RenderSettings s;
    s.camera = Camera::perspective({0.3, 0.4, 4.0}, {0, 0, 0}, {0, 1, 0}, 40.0, {80, 64});
    s.aovs = {"total", "k1", "k2", "depth"};
    s.transfer = TransferFunction::preset("total", 2.0);
    RenderStats stats;
    const Image img = render(*grid, s, &stats);
    maybeSave(img, "levelset_sphere_total");
    const auto& A = img.channel("A");
    const auto& total = img.channel("total");
    const auto& k1 = img.channel("k1");
    const auto& k2 = img.channel("k2");
    const auto& depth = img.channel("depth");
    int hits = 0;
    double maxTotal = 0.0, maxDepth = 0.0;
    for (int y = 0; y < 64; ++y) {
        for (int x = 0; x < 80; ++x) {
            const int i = y * 80 + x;
            if (A[i] == 0.0f) continue;
            ++hits;
            // Analytic ray-sphere distance.
            const Ray ray = s.camera.pixelRay(x, y);
            const double b = ray.origin.dot(ray.dir);
            const double disc = b * b - (ray.origin.squaredNorm() - r * r);
            if (disc < 0.02) continue;  // grazing rays
            const double tExact = -b - std::sqrt(disc);
            EXPECT_NEAR(depth[i], tExact, 0.5 * dx);
            // Radial distance of the hit from the sphere, in voxels (depth error / cos).
            maxDepth = std::max(maxDepth, std::abs(ray.at(depth[i]).norm() - r) / dx);
            maxTotal = std::max(maxTotal, std::abs(total[i] - std::sqrt(2.0) / r));
            EXPECT_NEAR(k1[i], 1.0 / r, 0.02);
            EXPECT_NEAR(k2[i], 1.0 / r, 0.02);
        }
    }
    EXPECT_GT(hits, 1000);
    EXPECT_LT(maxTotal, 0.02 * std::sqrt(2.0));
    // B-spline smoothing moves the zero set by (dx^2/6) laplacian(f) = dx/60 here.
    EXPECT_LT(maxDepth, 0.03);
    std::printf("level-set sphere: max |total - sqrt2/r| %.3e, max radial error of the hit %.3e voxels\n",
                maxTotal, maxDepth);
}

}  // namespace
}  // namespace curvflow::render
