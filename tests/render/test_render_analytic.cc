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

// Torus SDF: k1 = 1/r (around the tube), k2 = cos(theta) / (R + r cos(theta)) where theta is
// the angle around the tube measured from the outer equator.
TEST(RenderSurface, TorusPrincipalCurvatureAovs) {
    const double R = 0.6, r = 0.25, dx = 0.025;
    auto grid = test::bandGrid([&](const Eigen::Vector3d& x) { return test::torusSdf(x, R, r); },
                               0.9, dx, 3.0);
    RenderSettings s;
    s.camera = Camera::orthographic({0, -2.0, 2.0}, {0, 0, 0}, {0, 0, 1}, 2.0, {72, 72});
    s.aovs = {"depth", "k1", "k2"};
    s.transfer = TransferFunction::preset("k1k2", 1.0 / r);
    const Image img = render(*grid, s);
    maybeSave(img, "torus_k1k2");
    const auto& A = img.channel("A");
    const auto& depth = img.channel("depth");
    const auto& k1 = img.channel("k1");
    const auto& k2 = img.channel("k2");
    int hits = 0, negative = 0;
    double e1 = 0.0, e2 = 0.0;
    for (int y = 0; y < 72; ++y) {
        for (int x = 0; x < 72; ++x) {
            const int i = y * 72 + x;
            if (A[i] == 0.0f) continue;
            const Ray ray = s.camera.pixelRay(x, y);
            const Eigen::Vector3d p = ray.at(depth[i]);
            const double q = std::hypot(p.x(), p.y()) - R;
            const double cosTheta = q / std::hypot(q, p.z());
            const double kTube = 1.0 / r, kRing = cosTheta / (R + r * cosTheta);
            // Skip near-silhouette pixels, where the hit point is sensitive to the depth.
            Eigen::Vector3d n(p.x(), p.y(), 0.0);
            n = (q * n.normalized() + Eigen::Vector3d(0, 0, p.z())).normalized();
            if (std::abs(n.dot(ray.dir)) < 0.2) continue;
            ++hits;
            negative += kRing < 0;
            e1 = std::max(e1, std::abs(k1[i] - std::max(kTube, kRing)));
            e2 = std::max(e2, std::abs(k2[i] - std::min(kTube, kRing)));
        }
    }
    EXPECT_GT(hits, 1500);
    EXPECT_GT(negative, 200);  // the saddle-shaped inner half is seen
    // Tube radius 10 voxels: bspline3 curvature error is a fraction of a percent of 1/r.
    EXPECT_LT(e1, 0.02 / r);
    EXPECT_LT(e2, 0.02 / r);
    std::printf("torus: %d pixels, max |k1 err| %.3e, max |k2 err| %.3e (1/r = %.1f)\n", hits, e1,
                e2, 1.0 / r);
}

// Eq. 5 on a sphere seen orthographically: the contour is the ring of image-space width T
// exactly (|v.n| <= sqrt(T/r (2 - T/r)) <=> distance from the centre >= r - T).
TEST(RenderSurface, ThicknessContoursHaveImageSpaceThicknessT) {
    const double R = 1.0, dx = 0.05;
    auto grid = test::quadraticSphere(R, dx, 1.4);
    for (double Tvox : {1.0, 2.5}) {
        RenderSettings s = orthoSettings(2.4, 160);
        s.filters = FilterSet::fromSpec("catmull-rom");
        s.shading = Shading::None;
        s.transfer = TransferFunction::preset("contours", 1.0, Tvox);
        const Image img = render(*grid, s);
        maybeSave(img, "sphere_contours_T" + std::to_string(Tvox));
        const double T = Tvox * dx, pixel = 2.4 / 160;
        const auto& G = img.channel("G");
        const auto& A = img.channel("A");
        int wrong = 0, dark = 0;
        for (int y = 0; y < 160; ++y) {
            for (int x = 0; x < 160; ++x) {
                const int i = y * 160 + x;
                const Ray ray = s.camera.pixelRay(x, y);
                const double rho = std::hypot(ray.origin.x(), ray.origin.y());
                if (A[i] == 0.0f || rho > R - 0.5 * dx) continue;  // silhouette pixels aside
                const bool isDark = G[i] < 0.5f;
                dark += isDark;
                // A pixel away from the ring's inner edge must be classified as Eq. 5 says.
                if (std::abs(rho - (R - T)) > pixel) wrong += isDark != (rho > R - T);
            }
        }
        EXPECT_EQ(wrong, 0) << "T = " << Tvox;
        const double ringPixels = M_PI * ((R - 0.5 * dx) * (R - 0.5 * dx) - (R - T) * (R - T)) /
                                  (pixel * pixel);
        EXPECT_NEAR(dark, ringPixels, 0.06 * ringPixels) << "T = " << Tvox;
    }
}

// Volume mode: the same Levoy shell sampled at 0.5 and 0.25 voxels gives the same image once
// opacity is corrected for the step (and a visibly different one without the correction).
TEST(RenderVolume, OpacityCorrectionMakesTheImageIndependentOfTheStep) {
    const double r = 1.0, dx = 0.05;
    auto grid = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        float(r), openvdb::Vec3f(0, 0, 0), float(dx), 5.0f);
    auto renderAt = [&](double step, double refStep) {
        RenderSettings s = orthoSettings(2.4, 64);
        s.mode = Mode::Volume;
        s.shading = Shading::None;
        s.stepVoxels = step;
        s.refineVoxels = std::min(1e-3, step);
        s.refStepVoxels = refStep;
        s.transfer = TransferFunction::fromJson(
            R"({"opacity": [{"levoy": {"iso": 0.0, "width-voxels": 3.0, "alpha": 0.25}}]})");
        RenderStats st;
        Image img = render(*grid, s, &st);
        return std::make_pair(img, st);
    };
    const auto [a, sa] = renderAt(0.5, 1.0);
    const auto [b, sb] = renderAt(0.25, 1.0);
    const auto [c, sc] = renderAt(0.25, 0.25);  // no correction: opacity per sample as at 0.5
    maybeSave(a, "volume_shell_step0.5");
    double maxAB = 0.0, meanAC = 0.0, meanA = 0.0;
    const auto &Aa = a.channel("A"), &Ab = b.channel("A"), &Ac = c.channel("A");
    for (std::size_t i = 0; i < Aa.size(); ++i) {
        maxAB = std::max(maxAB, double(std::abs(Aa[i] - Ab[i])));
        meanAC += std::abs(Aa[i] - Ac[i]) / Aa.size();
        meanA += Aa[i] / Aa.size();
    }
    EXPECT_GT(meanA, 0.2);
    EXPECT_LT(maxAB, 0.02);   // stated tolerance: 0.02 in alpha
    EXPECT_GT(meanAC, 0.05);  // the correction matters
    EXPECT_GT(sb.samples, sa.samples);
    std::printf("opacity correction: max |A(0.5) - A(0.25)| = %.4f; uncorrected mean diff %.4f\n",
                maxAB, meanAC);
}

}  // namespace
}  // namespace curvflow::render
