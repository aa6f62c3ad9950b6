// SPDX-License-Identifier: Apache-2.0
/// Surface measures (surface_measures.h): area, enclosed volume, total-curvature energy and
/// mean curvature of analytic shapes, the batched kernel against the formulas written out
/// voxel by voxel, and its plain and AVX2 instantiations against each other.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <limits>

#include "curvature/util/simd.h"
#include "levelset/narrow_band.h"
#include "levelset/scenes.h"
#include "levelset/surface_measures.h"
#include "levelset_test_support.h"

using namespace curvflow;
using namespace curvflow::levelset;
using curvflow::levelset::test::sameBits;

TEST(Measures, SphereAreaVolumeEnergy) {
    auto grid = makeScene("sphere,voxels=48");
    const SurfaceMeasures m = measureSurface(*grid);
    EXPECT_NEAR(m.area, 4.0 * M_PI, 0.02 * 4.0 * M_PI);
    EXPECT_NEAR(m.volume, 4.0 / 3.0 * M_PI, 0.02 * 4.0 / 3.0 * M_PI);
    EXPECT_NEAR(m.energy, 8.0 * M_PI, 0.05 * 8.0 * M_PI);  // kT^2 = 2/r^2, area 4 pi r^2
    EXPECT_NEAR(m.meanKappa, 2.0, 0.05);
    EXPECT_TRUE(m.finite);
    const SurfaceMeasures serial = measureSurface(*grid, false);
    EXPECT_EQ(serial.area, m.area);
    EXPECT_EQ(serial.energy, m.energy);
}

namespace {
/// measureSurface's integrals written out voxel by voxel through a tree accessor: the
/// 19-point central differences, kappa = (|g|^2 tr H - g.H.g)/|g|^3, K = g.adj(H).g/|g|^4,
/// the smeared delta (1 + cos(pi phi/eps))/(2 eps), eps = 1.5 dx.
SurfaceMeasures referenceMeasures(const openvdb::FloatGrid& phi) {
    const double dx = phi.voxelSize()[0], eps = 1.5 * dx;
    auto acc = phi.getConstAccessor();
    auto v = [&](const openvdb::Coord& c, int x, int y, int z) {
        return double(acc.getValue(c.offsetBy(x, y, z)));
    };
    SurfaceMeasures m;
    double xdotn = 0.0, kappaSum = 0.0;
    for (auto it = phi.cbeginValueOn(); it; ++it) {
        ++m.bandVoxels;
        const double p = *it;
        if (std::abs(p) < dx) ++m.interfaceVoxels;
        if (std::abs(p) >= eps) continue;
        const openvdb::Coord c = it.getCoord();
        const double g[3] = {0.5 * (v(c, 1, 0, 0) - v(c, -1, 0, 0)),
                             0.5 * (v(c, 0, 1, 0) - v(c, 0, -1, 0)),
                             0.5 * (v(c, 0, 0, 1) - v(c, 0, 0, -1))};
        Eigen::Matrix3d H;
        for (int a = 0; a < 3; ++a) {
            openvdb::Coord e(0, 0, 0);
            e[a] = 1;
            H(a, a) = v(c, e[0], e[1], e[2]) - 2.0 * p + v(c, -e[0], -e[1], -e[2]);
        }
        auto cross = [&](int a, int b) {
            openvdb::Coord ea(0, 0, 0), eb(0, 0, 0);
            ea[a] = 1;
            eb[b] = 1;
            const openvdb::Coord pp = ea + eb, pm = ea - eb;
            return 0.25 * (v(c, pp[0], pp[1], pp[2]) - v(c, pm[0], pm[1], pm[2]) -
                           v(c, -pm[0], -pm[1], -pm[2]) + v(c, -pp[0], -pp[1], -pp[2]));
        };
        H(0, 1) = H(1, 0) = cross(0, 1);
        H(0, 2) = H(2, 0) = cross(0, 2);
        H(1, 2) = H(2, 1) = cross(1, 2);
        const Eigen::Vector3d gv(g[0], g[1], g[2]);
        const double len = gv.norm();
        if (!(len > 0.0)) continue;
        Eigen::Matrix3d adj;  // adjugate: H adj(H) = det(H) I
        adj(0, 0) = H(1, 1) * H(2, 2) - H(1, 2) * H(2, 1);
        adj(1, 1) = H(0, 0) * H(2, 2) - H(0, 2) * H(2, 0);
        adj(2, 2) = H(0, 0) * H(1, 1) - H(0, 1) * H(1, 0);
        adj(0, 1) = adj(1, 0) = H(0, 2) * H(1, 2) - H(0, 1) * H(2, 2);
        adj(0, 2) = adj(2, 0) = H(0, 1) * H(1, 2) - H(0, 2) * H(1, 1);
        adj(1, 2) = adj(2, 1) = H(0, 1) * H(0, 2) - H(0, 0) * H(1, 2);
        const double kappa = (len * len * H.trace() - gv.dot(H * gv)) / (len * len * len) / dx;
        const double gauss = gv.dot(adj * gv) / std::pow(len, 4) / (dx * dx);
        const double w = (1.0 + std::cos(M_PI * p / eps)) / (2.0 * eps) * dx * dx * dx;
        const double gn = len / dx, kT2 = std::max(0.0, kappa * kappa - 2.0 * gauss);
        const openvdb::Vec3d x = phi.indexToWorld(c);
        m.area += w * gn;
        xdotn += w * (x[0] * g[0] + x[1] * g[1] + x[2] * g[2]) / dx;
        m.energy += w * gn * kT2;
        kappaSum += w * gn * kappa;
    }
    m.volume = xdotn / 3.0;
    m.meanKappa = kappaSum / m.area;
    return m;
}
}  // namespace

TEST(Measures, EqualTheVoxelByVoxelFormulasOnANoisyCreasedShape) {
    // The batched, leaf-buffer implementation against the formulas written out per voxel,
    // on a shape with creases, noise and voxels at every leaf boundary; and a band of half-
    // width 2, where the stencils of the outer voxels of the delta's support leave the band.
    for (int band : {4, 2}) {
        auto grid = makeScene("csg,voxels=40,noise=0.4,seed=5");
        resizeBand(*grid, band);
        const SurfaceMeasures ref = referenceMeasures(*grid);
        for (bool threaded : {false, true}) {
            const SurfaceMeasures m = measureSurface(*grid, threaded);
            EXPECT_NEAR(m.area, ref.area, 1e-12 * ref.area) << band;
            EXPECT_NEAR(m.volume, ref.volume, 1e-12 * ref.volume) << band;
            EXPECT_NEAR(m.energy, ref.energy, 1e-11 * ref.energy) << band;
            EXPECT_NEAR(m.meanKappa, ref.meanKappa, 1e-11 * std::abs(ref.meanKappa)) << band;
            EXPECT_EQ(m.bandVoxels, ref.bandVoxels);
            EXPECT_EQ(m.interfaceVoxels, ref.interfaceVoxels);
            EXPECT_TRUE(m.finite);
            // the kernel in its plain instantiation: the same bits (see also
            // PlainAndAvx2GiveTheSameBits)
            SurfaceMeasures plain;
            {
                const simd::ScopedIsa scalar(simd::Isa::Scalar);
                plain = measureSurface(*grid, threaded);
            }
            EXPECT_TRUE(sameBits(m.area, plain.area)) << band;
            EXPECT_TRUE(sameBits(m.volume, plain.volume)) << band;
            EXPECT_TRUE(sameBits(m.energy, plain.energy)) << band;
            EXPECT_TRUE(sameBits(m.meanKappa, plain.meanKappa)) << band;
        }
    }
}

TEST(Measures, TorusAreaVolumeEnergy) {
    // Ring radius R = 0.7, tube radius r = 0.3 (levelset/scenes.h): area 4 pi^2 R r, volume
    // 2 pi^2 R r^2; k1 = 1/r around the tube and k2 = cos(t) / (R + r cos(t)), so that the
    // energy integral of k1^2 + k2^2 is 4 pi^2 R^2 / (r sqrt(R^2 - r^2)) and the mean of
    // k1 + k2 over the area is 1/r (k2 integrates to 0). The inner side (k2 < 0, K < 0)
    // checks the sign conventions that the sphere cannot.
    const double R = 0.7, r = 0.3, pi2 = M_PI * M_PI;
    const double area = 4.0 * pi2 * R * r, volume = 2.0 * pi2 * R * r * r;
    const double energy = 4.0 * pi2 * R * R / (r * std::sqrt(R * R - r * r));
    for (int voxels : {48, 96}) {
        auto grid = makeScene("torus,voxels=" + std::to_string(voxels));
        const SurfaceMeasures m = measureSurface(*grid);
        const double tol = voxels == 48 ? 1.0 : 0.5;  // first order in dx at worst
        EXPECT_NEAR(m.area, area, 0.02 * tol * area) << voxels;
        EXPECT_NEAR(m.volume, volume, 0.02 * tol * volume) << voxels;
        EXPECT_NEAR(m.energy, energy, 0.05 * tol * energy) << voxels;
        EXPECT_NEAR(m.meanKappa, 1.0 / r, 0.05 * tol / r) << voxels;
        EXPECT_TRUE(m.finite);
        EXPECT_GT(m.interfaceVoxels, 0u);
        EXPECT_GT(m.bandVoxels, m.interfaceVoxels);
    }
}

TEST(Measures, PlainAndAvx2GiveTheSameBits) {
    // The per-voxel terms' kernel in its plain instantiation and in AVX2: every sum bit for
    // bit, on analytic, noisy and creased shapes, narrow and wide bands, 1 and 2 threads.
    if (simd::cpuBest() != simd::Isa::Avx2) GTEST_SKIP() << "no AVX2 on this CPU";
    for (const char* spec : {"sphere,voxels=32", "torus,voxels=40,noise=0.4,seed=2",
                             "csg,voxels=40,noise=0.4,seed=5"}) {
        for (int band : {2, 4}) {
            auto grid = makeScene(spec);
            resizeBand(*grid, band);
            for (bool threaded : {false, true}) {
                SurfaceMeasures plain;
                {
                    const simd::ScopedIsa scalar(simd::Isa::Scalar);
                    plain = measureSurface(*grid, threaded);
                }
                const SurfaceMeasures avx2 = measureSurface(*grid, threaded);
                EXPECT_TRUE(sameBits(plain.area, avx2.area)) << spec << " band " << band;
                EXPECT_TRUE(sameBits(plain.volume, avx2.volume)) << spec << " band " << band;
                EXPECT_TRUE(sameBits(plain.energy, avx2.energy)) << spec << " band " << band;
                EXPECT_TRUE(sameBits(plain.meanKappa, avx2.meanKappa)) << spec << " band " << band;
                EXPECT_EQ(plain.bandVoxels, avx2.bandVoxels);
                EXPECT_EQ(plain.interfaceVoxels, avx2.interfaceVoxels);
                EXPECT_EQ(plain.finite, avx2.finite);
            }
        }
    }
    // A non-finite value is reported by both.
    auto grid = makeScene("sphere,voxels=24");
    grid->tree().setValue(grid->cbeginValueOn().getCoord(), std::numeric_limits<float>::infinity());
    {
        const simd::ScopedIsa scalar(simd::Isa::Scalar);
        EXPECT_FALSE(measureSurface(*grid).finite);
    }
    EXPECT_FALSE(measureSurface(*grid).finite);
}
