// SPDX-License-Identifier: Apache-2.0
/// @file tests/render/test_render_patches.cc
/// @brief Fig. 8's grid of quadratic patches: at every patch centre the rendered k1, k2, depth
/// and k1k2 colour against the patch's exact curvatures (kappa_i, kappa_j).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "curvature/fields.h"
#include "render/image_io.h"
#include "render/render.h"

namespace curvflow::render {
namespace {

using curvature::FilterSet;
using curvature::Measure;
using curvature::QuadraticPatches;

/// The field as a narrow band (3 voxels each side), `voxels` across its non-flat extent, the
/// same sampling as `scene:patches`.
openvdb::FloatGrid::Ptr patchesGrid(const QuadraticPatches& f, int voxels, double& dx) {
    const double e = f.halfExtent();
    dx = 2.0 * e / voxels;
    const auto [zlo, zhi] = f.heightRange();
    const int m = static_cast<int>(std::ceil(e / dx)) + 1;
    curvature::SampleOptions so;
    so.bandWidth = 3.0 * dx;
    return curvature::sampleField(
        f, *openvdb::math::Transform::createLinearTransform(dx),
        openvdb::CoordBBox(openvdb::Coord(-m, -m, int(std::floor(zlo / dx)) - 4),
                           openvdb::Coord(m, m, int(std::ceil(zhi / dx)) + 4)),
        so);
}

TEST(QuadraticPatchesField, DerivativesAreExactAndCentresHaveTheirCurvatures) {
    const QuadraticPatches f(5, 1.5, 1.0, 0.3);
    // Finite differences of the value against the exact gradient and Hessian, everywhere
    // (cores, gutters, the flat outside).
    const double h = 1e-5;
    for (double x = -2.9; x < 2.9; x += 0.137) {
        for (double y = -2.9; y < 2.9; y += 0.211) {
            const Eigen::Vector3d p(x, y, 0.05);
            const curvature::FieldSample s = f.eval(p);
            EXPECT_DOUBLE_EQ(s.value, f.value(p));
            for (int a = 0; a < 3; ++a) {
                const Eigen::Vector3d e = Eigen::Vector3d::Unit(a) * h;
                EXPECT_NEAR((f.value(p + e) - f.value(p - e)) / (2 * h), s.gradient[a], 1e-7);
                const curvature::FieldSample sp = f.eval(p + e), sm = f.eval(p - e);
                for (int b = 0; b < 3; ++b) {
                    EXPECT_NEAR((sp.gradient[b] - sm.gradient[b]) / (2 * h), s.hessian(a, b), 1e-5);
                }
            }
            EXPECT_LE(s.gradient.norm(), 1.0 + 1e-12);  // |f| is a safe distance bound
        }
    }
    for (int i = 0; i < 5; ++i) {
        for (int j = 0; j < 5; ++j) {
            const Eigen::Vector3d c = f.center(i, j);
            const curvature::FieldSample s = f.eval(c);
            EXPECT_NEAR(s.value, 0.0, 1e-14);
            EXPECT_NEAR(s.gradient.head<2>().norm(), 0.0, 1e-14);
            // Level-set curvature with vertical gradient: H_tangential / |g| (sphere SDF: +1/r).
            EXPECT_NEAR(s.hessian(0, 0) / s.gradient.z(), f.curvature(i), 1e-12);
            EXPECT_NEAR(s.hessian(1, 1) / s.gradient.z(), f.curvature(j), 1e-12);
        }
    }
    EXPECT_NEAR(f.curvature(0), -1.5, 1e-15);
    EXPECT_NEAR(f.curvature(2), 0.0, 1e-15);
    EXPECT_NEAR(f.curvature(4), 1.5, 1e-15);
}

// Orthographic view from above with pixel centres on the patch centres: the hit there is the
// patch centre, whose principal curvatures are exactly (kappa_i, kappa_j). Both filter sets
// reproduce the core's quadratic (Catmull-Rom exactly, the B-spline up to a constant value
// bias dx^2/6 lap f, which moves the hit along z but not its curvature).
TEST(RenderPatches, CentrePixelsHaveThePatchCurvaturesAndK1K2Colour) {
    const double K = 1.0;
    const QuadraticPatches field(5, K, 1.0, 0.3);
    double dx = 0.0;
    auto grid = patchesGrid(field, 100, dx);
    const int m = 15, N = 5 * m;  // m odd: pixel centres fall on patch centres
    for (const char* set : {"catmull-rom", "bspline3"}) {
        SCOPED_TRACE(set);
        RenderSettings s;
        s.camera = Camera::orthographic({0, 0, 5}, {0, 0, 0}, {0, 1, 0}, 5.0, {N, N});
        s.filters = FilterSet::fromSpec(set);
        s.shading = Shading::None;
        s.transfer = TransferFunction::preset("k1k2", K);
        s.aovs = {"depth", "k1", "k2"};
        const Image img = render(*grid, s);
        if (const char* dir = std::getenv("CURVFLOW_TEST_IMAGES")) {
            writePng(std::filesystem::path(dir) / (std::string("patches_k1k2_") + set + ".png"), img);
        }
        auto at = [&](const char* ch, int x, int y) { return double(img.channel(ch)[y * N + x]); };
        TransferFunction tf = TransferFunction::preset("k1k2", K);
        tf.prepare(dx, 0.5 * dx, dx);
        double maxK = 0.0, maxDepthVoxels = 0.0, maxColour = 0.0;
        for (int i = 0; i < 5; ++i) {
            for (int j = 0; j < 5; ++j) {
                const Eigen::Vector3d c = field.center(i, j);
                const int px = m * i + m / 2, py = m * (4 - j) + m / 2;
                const Ray ray = s.camera.pixelRay(px, py);
                ASSERT_NEAR((ray.origin.head<2>() - c.head<2>()).norm(), 0.0, 1e-9);
                const double a = field.curvature(i), b = field.curvature(j);
                const double k1 = std::max(a, b), k2 = std::min(a, b);
                ASSERT_EQ(at("A", px, py), 1.0) << "patch " << i << "," << j;
                maxK = std::max({maxK, std::abs(at("k1", px, py) - k1),
                                 std::abs(at("k2", px, py) - k2)});
                double zHit = c.z();
                if (std::string(set) == "bspline3") zHit -= dx * dx * (a + b) / 6.0;
                maxDepthVoxels =
                    std::max(maxDepthVoxels, std::abs(at("depth", px, py) - (5.0 - zHit)) / dx);
                curvature::MeasureValues mv;
                mv[Measure::K1] = k1;
                mv[Measure::K2] = k2;
                const Eigen::Vector3d want = tf.color(mv);
                const Eigen::Vector3d got(at("R", px, py), at("G", px, py),
                                          at("B", px, py));
                maxColour = std::max(maxColour, (got - want).cwiseAbs().maxCoeff());
                // The table's meaning: domes red, bowls blue, saddles yellow, flat white.
                if (k2 > 0) { EXPECT_GT(got.x(), got.z() + 0.3) << "dome " << i << "," << j; }
                if (k1 < 0) { EXPECT_GT(got.z(), got.x() + 0.3) << "bowl " << i << "," << j; }
                if (k1 > 0 && k2 < 0) { EXPECT_GT(got.y(), got.z() + 0.3) << "saddle " << i << "," << j; }
                if (k1 == 0 && k2 == 0) { EXPECT_GT(got.minCoeff(), 0.99) << "flat " << i << "," << j; }
            }
        }
        EXPECT_LT(maxK, 1e-3 * K);
        EXPECT_LT(maxDepthVoxels, 1e-3);
        EXPECT_LT(maxColour, 2e-3);
        std::printf("[%s] max |k - kappa| %.2e (1/world), depth err %.2e voxel, colour err %.2e\n",
                    set, maxK, maxDepthVoxels, maxColour);
    }
}

}  // namespace
}  // namespace curvflow::render
