// SPDX-License-Identifier: Apache-2.0
/// The normal-map flows "iso" and "aniso" (normal_diffusion_flow.cc): against analytic
/// answers (a clean sphere stays, a noisy one becomes a sphere with a monotone energy, csg
/// edges kept, the odd-even ripple damped), their renormalisation and processing schedule,
/// and whole runs whose plain and AVX2 kernels, and one and more threads, give the same bits.
/// The kernels one by one: test_normal_diffusion_kernels.cc. Small grids (24-64 voxels).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "curvature/util/error.h"
#include "curvature/util/simd.h"
#include "levelset/evolver.h"
#include "levelset/narrow_band.h"
#include "levelset/scenes.h"
#include "levelset_test_support.h"

using namespace curvflow;
using namespace curvflow::levelset;
using namespace curvflow::levelset::test;

namespace {

/// Mean |offset| (voxels) of the zero crossing at the csg's convex box-edge samples.
double meanBoxEdgeOffset(const openvdb::FloatGrid& phi, const SceneSpec& spec) {
    double sum = 0.0;
    int n = 0;
    for (const CreaseSample& c : sceneCreases(spec)) {
        if (!c.convex || std::abs(c.pointWorld[2]) > 0.6) continue;  // box edges only
        const double off = creaseOffsetVoxels(phi, c);
        sum += std::isfinite(off) ? std::abs(off) : 10.0;
        ++n;
    }
    return sum / n;
}

/// RMS distance (voxels) to the true csg over central patches of the box faces (away from
/// every edge by >= 0.2 world units): the face roughness.
double faceRoughness(const openvdb::FloatGrid& phi, const SceneSpec& truth) {
    const double dx = phi.voxelSize()[0];
    auto acc = phi.getConstAccessor();
    double sumSq = 0.0;
    std::size_t n = 0;
    for (auto it = phi.cbeginValueOn(); it; ++it) {
        if (!(std::abs(*it) < dx)) continue;
        const openvdb::Vec3d x = projectToInterface(phi, acc, it.getCoord(), *it);
        const double ax = std::abs(x[0]), ay = std::abs(x[1]), az = std::abs(x[2]);
        const bool xFace = ax > 0.9 && ay < 0.35 && az < 0.35;
        const bool yFace = ay > 0.45 && ax > 0.5 && ax < 0.8 && az < 0.35;
        if (!xFace && !yFace) continue;
        const double d = sceneDistance(truth, x) / dx;
        sumSq += d * d;
        ++n;
    }
    return n ? std::sqrt(sumSq / double(n)) : 0.0;
}

/// RMS deviation (voxels) of the projected zero crossing from the best-fitting sphere about
/// the origin (radius = mean radius): how far the surface is from being a sphere.
double sphereDeviationVoxels(const openvdb::FloatGrid& phi) {
    const double dx = phi.voxelSize()[0], r = meanRadius(phi);
    auto acc = phi.getConstAccessor();
    double sumSq = 0.0;
    std::size_t n = 0;
    for (auto it = phi.cbeginValueOn(); it; ++it) {
        if (!(std::abs(*it) < dx)) continue;
        const openvdb::Vec3d x = projectToInterface(phi, acc, it.getCoord(), *it);
        sumSq += std::pow((x.length() - r) / dx, 2);
        ++n;
    }
    return n ? std::sqrt(sumSq / double(n)) : 0.0;
}

/// Odd-even amplitude (voxels) of the zero crossing along x on the csg's top face z = 0.55,
/// on the row y = 0.3 between the box edge and the cylinder: mean of (-1)^i (z_i - mean z).
double topFaceRipple(const openvdb::FloatGrid& phi) {
    auto acc = phi.getConstAccessor();
    const openvdb::Coord c =
        openvdb::Coord::round(phi.worldToIndex(openvdb::Vec3d(-0.6, 0.3, 0.55)));
    const int n = int(std::lround(0.45 / phi.voxelSize()[0]));  // x in [-0.825, -0.375]
    std::vector<double> z;
    for (int i = -n / 2; i < n - n / 2; ++i) {
        for (int k = c.z() - 3; k < c.z() + 3; ++k) {
            const float a = acc.getValue({c.x() + i, c.y(), k});
            const float b = acc.getValue({c.x() + i, c.y(), k + 1});
            if ((a < 0.f) != (b < 0.f)) {
                z.push_back(k + a / (a - b));
                break;
            }
        }
    }
    EXPECT_EQ(int(z.size()), n);
    double mean = 0.0, alt = 0.0;
    for (double v : z) mean += v / double(z.size());
    for (std::size_t i = 0; i < z.size(); ++i) alt += (i % 2 ? -1.0 : 1.0) * (z[i] - mean);
    return std::abs(alt) / double(z.size());
}

/// `steps` steps of `method` on a copy of `input`: every iteration's statistics, and the grid.
struct Steps {
    std::vector<StepStats> stats;
    openvdb::FloatGrid::Ptr grid;
};
Steps runSteps(const std::string& method, const openvdb::FloatGrid& input, const EvolverParams& p,
             int steps) {
    auto e = makeEvolver(method, input.deepCopy(), p);
    Steps r;
    r.stats.push_back(e->measure());
    for (int i = 0; i < steps; ++i) r.stats.push_back(e->step(e->dt()));
    r.grid = e->gridPtr();
    return r;
}

/// The same run with `a` and with `b`: the same statistics and the same grid, bit for bit.
void expectSameRuns(const Steps& a, const Steps& b, const std::string& what) {
    ASSERT_EQ(a.stats.size(), b.stats.size()) << what;
    for (std::size_t i = 0; i < a.stats.size(); ++i) {
        EXPECT_TRUE(sameStats(a.stats[i], b.stats[i])) << what << " iteration " << i;
    }
    EXPECT_EQ(differingBits(*a.grid, *b.grid), 0u) << what;
}

/// Six steps of iso and aniso on `input` with the default parameters and with `other`:
/// the same statistics and the same grid, bit for bit. Six steps include the renormalisation
/// after iteration 4 (in place), and the steps after it on the renormalised band.
void expectSameBits(const openvdb::FloatGrid& input, const EvolverParams& other) {
    for (const std::string& m : {std::string("iso"), std::string("aniso")}) {
        expectSameRuns(runSteps(m, input, {}, 6), runSteps(m, input, other, 6), m);
    }
}
void expectSameBits(const std::string& scene, const EvolverParams& other) {
    expectSameBits(*makeScene(scene), other);
}

}  // namespace

TEST(IsotropicFlow, CleanSphereStaysWhereItIs) {
    // Also "aniso": its odd-even damping term (compact minus central curvature) is O(dx^2) on
    // a smooth surface, not zero, so it may drift a little more.
    for (const char* method : {"iso", "aniso"}) {
        auto e = makeEvolver(method, makeScene("sphere,voxels=32"));
        const double dx = e->grid().voxelSize()[0];
        const double r0 = meanRadius(e->grid());
        StopRules rules;
        rules.maxIterations = 100;
        const RunResult r = run(*e, rules);
        ASSERT_EQ(r.status, RunStatus::Ok) << r.reason;
        const double drift = std::abs(meanRadius(e->grid()) - r0) / dx;
        std::printf("[%s clean sphere] radius drift %.4f voxels over 100 iterations\n", method,
                    drift);
        EXPECT_LT(drift, 0.05) << method;
    }
}

TEST(IsotropicFlow, NoisySphereBecomesASphereAndEnergyNeverIncreases) {
    const SceneSpec truth = parseSceneSpec("sphere,voxels=32");
    auto e = makeEvolver("iso", makeScene("sphere,voxels=32,noise=0.5,seed=2"));
    const double before = shapeError(e->grid(), truth).rmsVoxels;
    const double before1 = sphereDeviationVoxels(e->grid());
    std::printf("[sphere] clean discretisation RMS %.4f voxels\n",
                shapeError(*makeScene(truth), truth).rmsVoxels);
    // 450 iterations (simulated time 0.26 = 67 voxel^2): the fine noise goes within ~20
    // iterations, the long-wave part of the noise decays slowly (4.4x at 20, 7.7x at 100,
    // 8.9x at 200, 10.2x at 400 iterations).
    StopRules rules;
    rules.maxIterations = 450;
    double prev = std::numeric_limits<double>::infinity(), worstRise = 0.0;
    const RunResult r = run(*e, rules, [&](const openvdb::FloatGrid&, const StepStats& s) {
        worstRise = std::max(worstRise, (s.energy - prev) / prev);
        prev = s.energy;
        return true;
    });
    ASSERT_EQ(r.status, RunStatus::Ok) << r.reason;
    const double after = shapeError(e->grid(), truth).rmsVoxels;
    const double after1 = sphereDeviationVoxels(e->grid());
    std::printf("[iso noisy sphere] RMS to the true sphere %.4f -> %.4f voxels (%.1fx), to the "
                "best-fit sphere %.4f -> %.4f (%.1fx); energy %.4g -> %.4g, worst relative "
                "rise %.2g\n", before, after, before / after, before1, after1, before1 / after1,
                r.initial.energy, r.last.energy, worstRise);
    // The bar: the RMS distance to the true sphere falls at least 10x.
    EXPECT_GT(before / after, 10.0);
    EXPECT_GT(before1 / after1, 10.0);
    // Beyond round-off: between renormalisations phi drifts from a distance and, once the
    // sphere is smooth, that shows as energy rises of ~1e-4 (renormalisation cadence alone,
    // iterations 200-450); a step that raised the energy renormalises.
    EXPECT_LE(worstRise, 1e-9);
    EXPECT_LT(r.last.energy, 0.5 * r.initial.energy);
}

TEST(AnisotropicFlow, KeepsCsgEdgesWhereIsotropicRoundsThem) {
    const SceneSpec truth = parseSceneSpec("csg,voxels=40");
    const std::string noisy = "csg,voxels=40,noise=0.5,seed=5";
    const double faces0 = faceRoughness(*makeScene(noisy), truth);
    double faces[2], edges[2];
    const char* methods[2] = {"iso", "aniso"};
    for (int m = 0; m < 2; ++m) {
        auto e = makeEvolver(methods[m], makeScene(noisy));
        StopRules rules;
        rules.maxIterations = 40;
        const RunResult r = run(*e, rules);
        ASSERT_EQ(r.status, RunStatus::Ok) << r.reason;
        if (m == 0) std::printf("[csg] initial mean box-edge offset %.3f voxels\n",
                                meanBoxEdgeOffset(*makeScene(noisy), truth));
        faces[m] = faceRoughness(e->grid(), truth);
        edges[m] = meanBoxEdgeOffset(e->grid(), truth);
        std::printf("[%s csg] face roughness %.3f -> %.3f voxels, mean box-edge offset %.3f "
                    "voxels, %.1f ms/iteration\n", methods[m], faces0, faces[m], edges[m],
                    1e3 * r.seconds / r.iterations);
    }
    EXPECT_LT(faces[1], 0.5 * faces0);     // anisotropic denoises the faces ...
    EXPECT_LT(edges[1], 0.5);              // ... and keeps the edges within half a voxel
    EXPECT_GT(edges[0], edges[1]);         // where isotropic rounds them more
}

TEST(AnisotropicFlow, DampsTheOddEvenRippleCentralDifferencesCannotSee) {
    // A +-0.1 voxel checkerboard along x on the clean csg: N0 and div N by central differences
    // do not see it. "aniso" adds g (kappa_c - div N0) and removes it; "iso" (without that term)
    // keeps it.
    auto rippled = [] {
        openvdb::FloatGrid::Ptr g = makeScene("csg,voxels=40");
        const float a = 0.1f * float(g->voxelSize()[0]);
        for (auto it = g->beginValueOn(); it; ++it)
            it.setValue(*it + (it.getCoord().x() % 2 ? a : -a));
        return g;
    };
    const double before = topFaceRipple(*rippled());
    double after[2];
    const char* methods[2] = {"iso", "aniso"};
    for (int m = 0; m < 2; ++m) {
        auto e = makeEvolver(methods[m], rippled());
        StopRules rules;
        rules.maxIterations = 20;
        ASSERT_EQ(run(*e, rules).status, RunStatus::Ok);
        after[m] = topFaceRipple(e->grid());
    }
    std::printf("[csg ripple] odd-even amplitude %.4f voxels -> %.4f (iso), %.4f (aniso) in 20 "
                "iterations\n", before, after[0], after[1]);
    EXPECT_GT(before, 0.05);
    EXPECT_LT(after[1], 0.2 * before);
    EXPECT_GT(after[0], 0.5 * before) << "iso has no odd-even damping (docs/levelset.md)";
}

TEST(Evolver, ThreadCountDoesNotChangeTheResult) {
    EvolverParams serial;
    serial.threaded = false;
    expectSameBits("csg,voxels=24,noise=0.5,seed=9", serial);
}

TEST(NormalDiffusionFlow, PlainAndAvx2KernelsGiveTheSameRuns) {
    // Every kernel of the flow (normals, weights, diffusion, conductance, divergence, the
    // compact curvature and its voxel-by-voxel edge cases, the refit and its statistics), the
    // in-place and the rebuilding renormalisation and the surface measures, run once in
    // their plain instantiation and once in AVX2: every iteration's statistics and the grid
    // bit for bit, in runs that take each path of a step.
    if (simd::cpuBest() != simd::Isa::Avx2) GTEST_SKIP() << "no AVX2 on this CPU";
    auto both = [](const std::string& method, const openvdb::FloatGrid& input,
                   const EvolverParams& p, int steps, const std::string& what) -> Steps {
        Steps plain;
        {
            simd::ScopedIsa scalar(simd::Isa::Scalar);
            plain = runSteps(method, input, p, steps);
        }
        EXPECT_EQ(simd::active(), simd::Isa::Avx2);
        const Steps avx2 = runSteps(method, input, p, steps);
        expectSameRuns(plain, avx2, method + " " + what);
        return avx2;
    };
    const openvdb::FloatGrid::Ptr csg = makeScene("csg,voxels=24,noise=0.5,seed=3");
    EvolverParams p;
    for (const char* m : {"iso", "aniso"}) both(m, *csg, p, 8, "defaults (iso: normals every 4th)");
    p.normalEvery = 3;
    p.refitIterations = 2;
    for (const char* m : {"iso", "aniso"}) both(m, *csg, p, 7, "normals every 3rd, 2 refits");
    p = {};
    p.refitIterations = 3;
    p.renormEvery = 1;
    p.regularizationIterations = 0;
    for (const char* m : {"iso", "aniso"}) both(m, *csg, p, 4, "3 refits, no regularisation");
    // phi 2.5 times as steep as a distance (the band not rebuilt before the first step):
    // then voxels within 1.5 voxels of the interface have face neighbours outside the inner
    // band (the compact curvature takes them one by one, from the flat band)
    openvdb::FloatGrid::Ptr steep = csg->deepCopy();
    for (auto it = steep->beginValueAll(); it; ++it) it.setValue(2.5f * *it);
    for (const char* m : {"iso", "aniso"}) both(m, *steep, {}, 6, "steep");
    // the interface 1.7 voxels from the middle of the band: the first step rebuilds the band
    openvdb::FloatGrid::Ptr shifted = makeScene("sphere,voxels=24,noise=0.3,seed=4");
    resizeBand(*shifted, 4);
    const float dx = float(shifted->voxelSize()[0]);
    for (auto it = shifted->beginValueOn(); it; ++it) it.setValue(*it + 1.7f * dx);
    EvolverParams rare;
    rare.renormEvery = 1000;
    for (const char* m : {"iso", "aniso"}) {
        const Steps r = both(m, *shifted, rare, 5, "band rebuilt");
        EXPECT_FALSE(r.grid->tree().hasSameTopology(shifted->tree())) << m << ": rebuilt";
    }
}

TEST(Evolver, RenormalisesEveryKthIterationAndWhenTheInterfaceNearsTheBandEdge) {
    EvolverParams p;
    p.renormEvery = 3;
    auto e = makeEvolver("iso", makeScene("sphere,voxels=24,noise=0.3,seed=4"), p);
    for (int i = 1; i <= 7; ++i) {
        const StepStats s = e->step(e->dt());
        // A clean-ish sphere moves far less than half a voxel in 7 iterations: only the
        // cadence renormalises (iterations 3 and 6).
        EXPECT_EQ(s.renormSeconds > 0.0, i % 3 == 0) << "iteration " << i;
    }
    // mcf renormalises every iteration whatever renormEvery says.
    auto m = makeEvolver("mcf", makeScene("sphere,voxels=24"), p);
    EXPECT_GT(m->step(m->dt()).renormSeconds, 0.0);

    // Shift the interface by 1.7 voxels towards the inside edge: the band's inner edge (at 4
    // voxels after the tracker) is then 2.3 < 4 - 1.5 voxels from it, so the first step
    // renormalises, and afterwards no edge voxel is that near any more.
    p.renormEvery = 1000;
    openvdb::FloatGrid::Ptr shifted = makeScene("sphere,voxels=24");
    resizeBand(*shifted, 4);
    const float dx = float(shifted->voxelSize()[0]);
    for (auto it = shifted->beginValueOn(); it; ++it) it.setValue(*it + 1.7f * dx);
    auto f = makeEvolver("iso", shifted, p);
    EXPECT_LT(nearestEdgeVoxel(f->grid()), 2.5);
    EXPECT_GT(f->step(f->dt()).renormSeconds, 0.0);
    EXPECT_GE(nearestEdgeVoxel(f->grid()), 2.5) << "rebuilt around the interface";

    EvolverParams bad;
    bad.renormEvery = 0;
    EXPECT_THROW(makeEvolver("iso", makeScene("sphere,voxels=16"), bad), ConfigError);
}

TEST(Evolver, RenormalisesInPlaceUntilTheInterfaceNearsTheBandEdgeThenRebuilds) {
    // With the interface well inside the band, a renormalisation keeps the band's voxels
    // (no dilation, no trim); when it nears the edge, the band is rebuilt around it.
    EvolverParams p;
    p.renormEvery = 1;
    auto sameTopology = [](const openvdb::FloatGrid& a, const openvdb::FloatGrid& b) {
        return a.tree().hasSameTopology(b.tree());
    };
    for (const std::string m : {"iso", "aniso"}) {
        auto e = makeEvolver(m, makeScene("sphere,voxels=24,noise=0.3,seed=4"), p);
        const openvdb::FloatGrid::Ptr before = e->grid().deepCopy();
        for (int i = 1; i <= 3; ++i) {
            const StepStats s = e->step(e->dt());
            EXPECT_GT(s.renormSeconds, 0.0) << m << " iteration " << i;
            EXPECT_TRUE(sameTopology(*before, e->grid())) << m << " iteration " << i;
        }
        // Every value is within the band: +-background.
        const float bg = e->grid().background();
        for (auto it = e->grid().cbeginValueOn(); it; ++it) ASSERT_LE(std::abs(*it), bg);
    }
    // Shifted by 1.7 voxels (as above): the first renormalisation rebuilds the band.
    openvdb::FloatGrid::Ptr shifted = makeScene("sphere,voxels=24");
    resizeBand(*shifted, 4);
    const float dx = float(shifted->voxelSize()[0]);
    for (auto it = shifted->beginValueOn(); it; ++it) it.setValue(*it + 1.7f * dx);
    auto f = makeEvolver("iso", shifted, p);
    const openvdb::FloatGrid::Ptr before = f->grid().deepCopy();
    f->step(f->dt());
    EXPECT_FALSE(sameTopology(*before, f->grid()));
}

TEST(Evolver, NormalsProcessedEveryFourthIterationCostLittleAccuracy) {
    // normalEvery = 4: iteration 1 processes the normals as normalEvery = 1 does (same bits),
    // iteration 2 only refits to that target (different bits); after 40 iterations the RMS
    // distance to the true sphere is within 5 % (iso) and 10 % (aniso) of processing every
    // iteration, and both are far below the noise. The input's band is rebuilt first, so
    // that normalEvery = 4 does not rebuild it before processing (normalEvery = 1 never does:
    // AProcessingStepRebuildsABandNearItsEdgeFirst).
    const SceneSpec truth = parseSceneSpec("sphere,voxels=32");
    openvdb::FloatGrid::Ptr input = makeScene("sphere,voxels=32,noise=0.5,seed=2");
    resizeBand(*input, 4);
    renormalize(*input, EvolverParams{}.renormIterations);
    for (const std::string& m : {std::string("iso"), std::string("aniso")}) {
        EvolverParams every, fourth;
        every.normalEvery = 1;  // (iso's default is 4)
        fourth.normalEvery = 4;
        auto a = makeEvolver(m, input->deepCopy(), every);
        auto b = makeEvolver(m, input->deepCopy(), fourth);
        const double noisy = shapeError(a->grid(), truth).rmsVoxels;
        a->step(a->dt());
        b->step(b->dt());
        EXPECT_EQ(differingVoxels(a->grid(), b->grid()), 0u) << m;
        a->step(a->dt());
        b->step(b->dt());
        EXPECT_GT(differingVoxels(a->grid(), b->grid()), 0u) << m;
        for (int i = 2; i < 40; ++i) {
            a->step(a->dt());
            b->step(b->dt());
        }
        const double ea = shapeError(a->grid(), truth).rmsVoxels;
        const double eb = shapeError(b->grid(), truth).rmsVoxels;
        std::printf("[%s noisy sphere, 40 iterations] RMS error %.4f -> %.4f voxels (normals "
                    "every iteration), %.4f (every 4th)\n", m.c_str(), noisy, ea, eb);
        EXPECT_LT(ea, 0.25 * noisy) << m;
        EXPECT_LT(eb, (m == "iso" ? 1.05 : 1.10) * ea) << m;
    }
}

TEST(Evolver, AProcessingStepRebuildsABandNearItsEdgeFirst) {
    // The noisy torus's band edge is 2.70 voxels from the interface (a rebuild puts it at 3):
    // not near enough to force a rebuild (4 - 1.5 voxels), but the normals processed on it at
    // the first step would be thrown away at iteration 13, when the edge drifted to 2.5, and
    // processed again. A processing step rebuilds the band first when its edge is within
    // halfWidth - 1.25 voxels (when the normals are reused: normalEvery > 1). On ITK's
    // schedule (normals every 100 iterations) the band is then rebuilt at the first step and
    // never again in 20 iterations: the normals are processed once, as ITK's are.
    for (const std::string m : {"iso", "aniso"}) {
        EvolverParams p;
        p.normalEvery = 100;
        auto e = makeEvolver(m, makeScene("torus,voxels=64,noise=0.5,seed=1"), p);
        ASSERT_EQ(e->halfWidthVoxels(), 4) << m;
        const double edge0 = nearestEdgeVoxel(e->grid());
        EXPECT_GT(edge0, 2.5) << m;   // no forced rebuild
        EXPECT_LT(edge0, 2.75) << m;  // but due before processing
        const openvdb::FloatGrid::Ptr input = e->grid().deepCopy();
        EXPECT_GT(e->step(e->dt()).renormSeconds, 0.0) << m;  // (renormEvery is 4)
        EXPECT_FALSE(input->tree().hasSameTopology(e->grid().tree())) << m << ": rebuilt";
        EXPECT_GE(nearestEdgeVoxel(e->grid()), 2.9) << m;
        const openvdb::FloatGrid::Ptr first = e->grid().deepCopy();
        for (int i = 2; i <= 20; ++i) e->step(e->dt());
        EXPECT_TRUE(first->tree().hasSameTopology(e->grid().tree())) << m << ": no rebuild later";
    }
    // Normals processed every iteration are never reused, so the same band is not rebuilt
    // early (aniso's default; the first step keeps the band's voxels).
    EvolverParams every;
    every.normalEvery = 1;
    auto e = makeEvolver("aniso", makeScene("torus,voxels=64,noise=0.5,seed=1"), every);
    const openvdb::FloatGrid::Ptr input = e->grid().deepCopy();
    EXPECT_EQ(e->step(e->dt()).renormSeconds, 0.0);
    EXPECT_TRUE(input->tree().hasSameTopology(e->grid().tree()));
}
