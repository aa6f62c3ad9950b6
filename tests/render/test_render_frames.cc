// SPDX-License-Identifier: Apache-2.0
/// @file tests/render/test_render_frames.cc
/// @brief Invariances of the raycaster: the same analytic field sampled under axis-aligned,
/// rotated and sheared index-to-world maps renders the same AOVs with the same world camera;
/// surface mode and volume mode with a sharp opacity step at the isovalue agree.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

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

void maybeSave(const Image& img, const std::string& name) {
    if (const char* dir = std::getenv("CURVFLOW_TEST_IMAGES")) {
        writePng(std::filesystem::path(dir) / (name + ".png"), img);
    }
}

/// `field` as a narrow band (halfWidth world units) on the lattice xWorld = A i + t, over
/// the index box that covers the world cube [-extent, extent]^3.
openvdb::FloatGrid::Ptr sampleUnder(const curvature::Field& field, const Eigen::Matrix3d& A,
                                    const Eigen::Vector3d& t, double extent, double halfWidth) {
    const openvdb::math::Transform::Ptr xf = curvature::makeTransform(A, t);
    const Eigen::Matrix3d Ainv = A.inverse();
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e30), hi = -lo;
    for (int c = 0; c < 8; ++c) {
        const Eigen::Vector3d w((c & 1) ? extent : -extent, (c & 2) ? extent : -extent,
                                (c & 4) ? extent : -extent);
        const Eigen::Vector3d i = Ainv * (w - t);
        lo = lo.cwiseMin(i);
        hi = hi.cwiseMax(i);
    }
    curvature::SampleOptions so;
    so.bandWidth = halfWidth;
    return curvature::sampleField(
        field, *xf,
        openvdb::CoordBBox(openvdb::Coord(int(std::floor(lo.x())), int(std::floor(lo.y())),
                                          int(std::floor(lo.z()))),
                           openvdb::Coord(int(std::ceil(hi.x())), int(std::ceil(hi.y())),
                                          int(std::ceil(hi.z())))),
        so);
}

/// (|x|^2 - R^2) / (2R): a quadratic in world coordinates, so a quadratic in index
/// coordinates under any affine map, reproduced exactly by Catmull-Rom on every lattice.
curvature::Polynomial quadraticSphere(double R) {
    curvature::Polynomial p;
    p.coef(2, 0, 0) = p.coef(0, 2, 0) = p.coef(0, 0, 2) = 1.0 / (2 * R);
    p.coef(0, 0, 0) = -R / 2;
    return p;
}

struct Lattice {
    std::string name;
    Eigen::Matrix3d A;
    Eigen::Vector3d t;
};

/// Axis-aligned, rotated (30 deg about (1, 2, 3)) and sheared (plus anisotropic) maps with
/// edges of about dx, origins off the world origin.
std::vector<Lattice> lattices(double dx) {
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(30.0 * M_PI / 180.0, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    Eigen::Matrix3d S;
    S << 1.0, 0.25, 0.0,  //
        0.0, 1.1, -0.2,   //
        0.1, 0.0, 0.95;
    return {{"axis-aligned", dx * Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()},
            {"rotated", dx * R, Eigen::Vector3d(0.013, -0.021, 0.007)},
            {"sheared", dx * S * R, Eigen::Vector3d(-0.017, 0.011, 0.003)}};
}

RenderSettings frameSettings(const char* filters) {
    RenderSettings s;
    // Perspective, off-axis: no symmetry of the camera with any lattice axis.
    s.camera = Camera::perspective({3.0, 2.0, 4.0}, {0.05, -0.03, 0.02}, {0, 1, 0}, 28.0, {64, 64});
    s.filters = FilterSet::fromSpec(filters);
    s.shading = Shading::None;
    s.transfer = TransferFunction::colorBy(Measure::Mean, -3.0, 3.0);  // for the PNGs only
    s.aovs = {"depth", "k1", "k2", "mean"};
    return s;
}

/// Max |a - b| of a channel over the pixels both images cover fully and that are at least
/// `margin` pixels inside both (grazing rays may hit on one lattice and miss on the other).
double maxDiffWhereBothHit(const Image& a, const Image& b, const std::string& ch, int* count,
                           double* mean = nullptr) {
    const auto& A = a.channel("A");
    const auto& B = b.channel("A");
    const auto& x = a.channel(ch);
    const auto& y = b.channel(ch);
    const int w = a.width(), h = a.height();
    double m = 0.0, sum = 0.0;
    int n = 0;
    for (int j = 1; j + 1 < h; ++j) {
        for (int i = 1; i + 1 < w; ++i) {
            bool ok = true;
            for (int dj = -1; dj <= 1 && ok; ++dj) {
                for (int di = -1; di <= 1 && ok; ++di) {
                    const int k = (j + dj) * w + (i + di);
                    ok = A[k] == 1.0f && B[k] == 1.0f;
                }
            }
            if (!ok) continue;
            ++n;
            const double d = std::abs(x[j * w + i] - y[j * w + i]);
            m = std::max(m, d);
            sum += d;
        }
    }
    if (count) *count = n;
    if (mean) *mean = n ? sum / n : 0.0;
    return m;
}

// A quadratic sphere with Catmull-Rom: every lattice reproduces the field exactly, so every
// lattice must give k1 = k2 = 1/R and the analytic depth. Any index-space assumption in the
// span finder, the marcher, the step length or the probe's chain rule breaks this.
TEST(RenderFrames, QuadraticSphereIsExactOnRotatedAndShearedLattices) {
    const double R = 1.0, dx = 0.05;
    const curvature::Polynomial f = quadraticSphere(R);
    const RenderSettings s = frameSettings("catmull-rom");
    for (const Lattice& L : lattices(dx)) {
        SCOPED_TRACE(L.name);
        auto grid = sampleUnder(f, L.A, L.t, 1.35, 4 * dx);
        const Image img = render(*grid, s);
        maybeSave(img, "frames_quadratic_" + L.name);
        const auto& A = img.channel("A");
        int hits = 0;
        double maxK = 0.0, maxDepth = 0.0;
        for (int y = 0; y < 64; ++y) {
            for (int x = 0; x < 64; ++x) {
                const int i = y * 64 + x;
                if (A[i] != 1.0f) continue;
                const Ray ray = s.camera.pixelRay(x, y);
                // Analytic ray-sphere distance (the sphere is centred at the origin).
                const double b = ray.origin.dot(ray.dir);
                const double c = ray.origin.squaredNorm() - R * R;
                const double disc = b * b - c;
                if (disc < 0.05) continue;  // grazing: the chord is shorter than a few steps
                ++hits;
                maxDepth = std::max(maxDepth, std::abs(img.channel("depth")[i] - (-b - std::sqrt(disc))) / dx);
                maxK = std::max({maxK, std::abs(img.channel("k1")[i] - 1.0 / R),
                                 std::abs(img.channel("k2")[i] - 1.0 / R),
                                 std::abs(img.channel("mean")[i] - 1.0 / R)});
            }
        }
        EXPECT_GT(hits, 1000);
        EXPECT_LT(maxDepth, 1e-3);  // voxels (edge dx)
        EXPECT_LT(maxK, 1e-3);      // 1/world: 0.1 % of 1/R
        std::printf("[%s] %d pixels: max depth error %.2e voxel, max |k - 1/R| %.2e\n",
                    L.name.c_str(), hits, maxDepth, maxK);
    }
}

// A torus SDF with the B-spline set (not exact: the reconstruction error depends on where the
// lattice points fall), a saddle-shaped inner half included: the AOVs of the rotated and
// sheared lattices agree with the axis-aligned ones.
TEST(RenderFrames, TorusAovsAgreeAcrossLattices) {
    const double dx = 0.04, Rmaj = 0.8, r = 0.35;
    const curvature::TorusSdf f(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.2, 1.0, 0.1), Rmaj, r);
    const RenderSettings s = frameSettings("bspline3");
    std::vector<Image> imgs;
    for (const Lattice& L : lattices(dx)) {
        auto grid = sampleUnder(f, L.A, L.t, 1.3, 4 * dx);
        imgs.push_back(render(*grid, s));
        maybeSave(imgs.back(), "frames_torus_" + L.name);
    }
    for (int k = 1; k < 3; ++k) {
        SCOPED_TRACE(lattices(dx)[k].name);
        int n = 0;
        double meanDepth = 0.0;
        const double dDepth = maxDiffWhereBothHit(imgs[0], imgs[k], "depth", &n, &meanDepth) / dx;
        meanDepth /= dx;
        const double dk1 = maxDiffWhereBothHit(imgs[0], imgs[k], "k1", nullptr);
        const double dk2 = maxDiffWhereBothHit(imgs[0], imgs[k], "k2", nullptr);
        const double dm = maxDiffWhereBothHit(imgs[0], imgs[k], "mean", nullptr);
        EXPECT_GT(n, 800);
        // Tolerances: depth 0.02 voxel on average and 0.3 voxel at worst (the B-spline moves
        // the surface by dx^2/6 times the second derivatives along the lattice axes, which
        // differ between lattices, and grazing rays turn that into larger depth changes);
        // 2 % of the tube curvature 1/r in k1, k2 and mean at every pixel.
        EXPECT_LT(meanDepth, 0.02);
        EXPECT_LT(dDepth, 0.3);
        EXPECT_LT(dk1, 0.02 / r);
        EXPECT_LT(dk2, 0.02 / r);
        EXPECT_LT(dm, 0.02 / r);
        std::printf("[%s] %d pixels: mean |d depth| %.3g voxel, max %.3g, |d k1| %.3g, |d k2| %.3g, "
                    "|d mean| %.3g (1/r = %.3g)\n",
                    lattices(dx)[k].name.c_str(), n, meanDepth, dDepth, dk1, dk2, dm, 1.0 / r);
    }
}

// Volume mode's AOVs are the opacity-weighted average of the composited samples (render.h).
// With an opacity step at the isovalue (0 above iso + w, 1 at and below iso - w, w = 0.05
// voxel) and a step of 0.1 voxel, the first sample past the surface is opaque, so the volume
// AOVs are the measures of a point at most step + 2w = 0.2 voxel past the surface-mode hit.
TEST(RenderFrames, VolumeModeWithASharpStepMatchesSurfaceMode) {
    const double dx = 0.05, R = 1.0;
    const curvature::SphereSdf sph(Eigen::Vector3d(0.02, -0.01, 0.0), R);
    auto grid = curvature::sampleFieldOnBox(sph, 57, Eigen::Vector3d::Constant(-1.4),
                                            Eigen::Vector3d::Constant(1.4),
                                            curvature::SampleOptions{4 * dx, 0.0f, "sphere"});
    RenderSettings s = frameSettings("bspline3");
    s.stepVoxels = 0.1;
    s.refineVoxels = 1e-3;
    const Image surf = render(*grid, s);
    RenderSettings v = s;
    v.mode = Mode::Volume;
    const double w = 0.05 * dx;
    Stage o;
    o.kind = Stage::Kind::OpacityTable;
    o.table = Table::make1D({Measure::Value, -w, w}, 2, 1, {1.0, 0.0});
    v.transfer.addOpacity(o);
    v.opacityCutoff = 0.99;
    const Image vol = render(*grid, v);
    maybeSave(surf, "frames_surface_mode");
    maybeSave(vol, "frames_volume_mode");
    int n = 0;
    const double dDepth = maxDiffWhereBothHit(surf, vol, "depth", &n) / dx;
    const double dk1 = maxDiffWhereBothHit(surf, vol, "k1", nullptr);
    const double dk2 = maxDiffWhereBothHit(surf, vol, "k2", nullptr);
    const double dm = maxDiffWhereBothHit(surf, vol, "mean", nullptr);
    EXPECT_GT(n, 1500);
    // Depth: the sample lies up to 0.2 voxel along the ray past the surface hit (the ray is not
    // normal to the surface, so along-ray distance is bounded by the steps, not the normal).
    EXPECT_LT(dDepth, 0.2 + 1e-3);
    // Curvature at normal distance d < 0.2 voxel inside the sphere: 1/(R - d) - 1/R < 1.1e-2/R,
    // plus the B-spline's own variation: 2 % of 1/R.
    EXPECT_LT(dk1, 0.02 / R);
    EXPECT_LT(dk2, 0.02 / R);
    EXPECT_LT(dm, 0.02 / R);
    std::printf("%d pixels: max |d depth| %.3g voxel, |d k1| %.3g, |d k2| %.3g, |d mean| %.3g\n",
                n, dDepth, dk1, dk2, dm);
}

}  // namespace
}  // namespace curvflow::render
