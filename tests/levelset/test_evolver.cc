// SPDX-License-Identifier: Apache-2.0
/// Evolvers against analytic laws: sphere under mean-curvature flow, sphere fixed under
/// total-curvature flow, noise removal, crease keeping, fourth-order stability bound, failure
/// statuses, stop rules, thread-count independence. Small grids (24-48 voxels).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <vector>

#include "curvature/util/cpu.h"
#include "curvature/util/error.h"
#include "levelset/evolver.h"
#include "levelset/narrow_band.h"
#include "levelset/scenes.h"

using namespace curvflow;
using namespace curvflow::levelset;

namespace {

/// Mean distance from the origin of the zero crossing (interface voxels projected onto
/// phi = 0 with the central-difference gradient), world units.
double meanRadius(const openvdb::FloatGrid& phi) {
    const double dx = phi.voxelSize()[0];
    auto acc = phi.getConstAccessor();
    double sum = 0.0;
    std::size_t n = 0;
    for (auto it = phi.cbeginValueOn(); it; ++it) {
        if (!(std::abs(*it) < dx)) continue;
        const openvdb::Coord ijk = it.getCoord();
        openvdb::Vec3d g;
        for (int a = 0; a < 3; ++a) {
            openvdb::Coord p = ijk, m = ijk;
            p[a] += 1;
            m[a] -= 1;
            g[a] = (acc.getValue(p) - acc.getValue(m)) / (2.0 * dx);
        }
        const openvdb::Vec3d x = phi.indexToWorld(ijk) - g * (double(*it) / g.lengthSqr());
        sum += x.length();
        ++n;
    }
    return n ? sum / double(n) : 0.0;
}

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
        const openvdb::Coord ijk = it.getCoord();
        openvdb::Vec3d g;
        for (int a = 0; a < 3; ++a) {
            openvdb::Coord p = ijk, m = ijk;
            p[a] += 1;
            m[a] -= 1;
            g[a] = (acc.getValue(p) - acc.getValue(m)) / (2.0 * dx);
        }
        const openvdb::Vec3d x = phi.indexToWorld(ijk) - g * (double(*it) / g.lengthSqr());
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
        const openvdb::Coord ijk = it.getCoord();
        openvdb::Vec3d g;
        for (int a = 0; a < 3; ++a) {
            openvdb::Coord p = ijk, m = ijk;
            p[a] += 1;
            m[a] -= 1;
            g[a] = (acc.getValue(p) - acc.getValue(m)) / (2.0 * dx);
        }
        const openvdb::Vec3d x = phi.indexToWorld(ijk) - g * (double(*it) / g.lengthSqr());
        sumSq += std::pow((x.length() - r) / dx, 2);
        ++n;
    }
    return n ? std::sqrt(sumSq / double(n)) : 0.0;
}

}  // namespace

TEST(MeanCurvatureFlow, SphereFollowsRSquaredLawAndConvergesInDx) {
    // r(t)^2 = r0^2 - 4t for speed kappa = k1 + k2 (OpenVDB's mean (k1+k2)/2 would give 2t).
    const double T = 0.03;
    double err[2] = {0, 0};
    const int res[2] = {24, 48};
    for (int i = 0; i < 2; ++i) {
        auto e = makeEvolver("mcf", makeScene("sphere,voxels=" + std::to_string(res[i])));
        StopRules rules;
        rules.maxIterations = 0;
        rules.maxTime = T;
        const RunResult r = run(*e, rules);
        ASSERT_EQ(r.status, RunStatus::Ok) << r.reason;
        EXPECT_NEAR(e->time(), T, 1e-12);
        const double exact = std::sqrt(1.0 - 4.0 * T);
        const double dx = e->grid().voxelSize()[0];
        err[i] = std::abs(meanRadius(e->grid()) - exact);
        std::printf("[mcf sphere] voxels %d: r %.5f exact %.5f error %.3g world = %.3f dx, %d it\n",
                    res[i], meanRadius(e->grid()), exact, err[i], err[i] / dx, r.iterations);
        EXPECT_LT(err[i], 0.5 * dx);  // stated O(dx) bound: half a voxel
    }
    EXPECT_LT(err[1], 0.5 * err[0] * 1.05);  // at least linear when dx halves
}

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

TEST(FourthOrderFlow, StableBelowItsBoundDivergesAbove) {
    for (double factor : {0.5, 4.0}) {
        EvolverParams p;
        p.dtFactor = factor;
        auto e = makeEvolver("fourth", makeScene("sphere,voxels=24,noise=0.3,seed=1"), p);
        StopRules rules;
        rules.maxIterations = 60;
        const RunResult r = run(*e, rules);
        std::printf("[fourth] dt factor %.1f: %s (%s) after %d iterations, energy %.4g -> %.4g\n",
                    factor, runStatusName(r.status), r.reason.c_str(), r.iterations,
                    r.initial.energy, r.last.energy);
        if (factor < 1.0) {
            EXPECT_EQ(r.status, RunStatus::Ok) << r.reason;
            EXPECT_EQ(r.iterations, 60);
            EXPECT_LE(r.last.energy, r.initial.energy * 1.01);
        } else {
            EXPECT_EQ(r.status, RunStatus::Diverged) << r.reason;
        }
    }
}

TEST(Run, NaNInputIsReportedAsDivergedNotThrown) {
    auto grid = makeScene("sphere,voxels=24");
    grid->tree().setValue(grid->cbeginValueOn().getCoord(), std::numeric_limits<float>::quiet_NaN());
    for (const std::string& m : methodNames()) {
        auto e = makeEvolver(m, grid->deepCopy());
        int calls = 0;
        const RunResult r = run(*e, StopRules{}, [&](const openvdb::FloatGrid&, const StepStats& s) {
            ++calls;
            EXPECT_FALSE(s.finite);
            return true;
        });
        EXPECT_EQ(r.status, RunStatus::Diverged) << m;
        EXPECT_NE(r.reason.find("NaN"), std::string::npos) << r.reason;
        EXPECT_EQ(r.iterations, 0);
        EXPECT_EQ(calls, 1);
    }
}

TEST(Run, StopRulesAndCollapse) {
    StopRules rules;
    rules.maxIterations = 1000;
    rules.rmsToleranceVoxels = 0.02;
    auto e = makeEvolver("iso", makeScene("sphere,voxels=24,noise=0.5"));
    RunResult r = run(*e, rules);
    EXPECT_EQ(r.status, RunStatus::Ok);
    EXPECT_LT(r.iterations, 1000);
    EXPECT_NE(r.reason.find("RMS"), std::string::npos) << r.reason;
    EXPECT_LT(r.last.rmsChangeVoxels, 0.02);

    // A small sphere under mean-curvature flow vanishes at t = r0^2 / 4: collapsed.
    auto small = makeEvolver("mcf", makeScene("sphere,voxels=12"));
    StopRules until;
    until.maxIterations = 0;
    until.maxTime = 0.5;
    r = run(*small, until);
    EXPECT_EQ(r.status, RunStatus::Collapsed) << r.reason;

    // Hook may stop the run.
    auto h = makeEvolver("mcf", makeScene("sphere,voxels=24"));
    int seen = -1;
    r = run(*h, StopRules{}, [&](const openvdb::FloatGrid&, const StepStats& s) {
        seen = s.iteration;
        return s.iteration < 3;
    });
    EXPECT_EQ(r.status, RunStatus::Ok);
    EXPECT_EQ(seen, 3);
    EXPECT_EQ(r.iterations, 3);
    EXPECT_THROW(run(*h, StopRules{0, 0.0}), ConfigError);
}

TEST(Evolver, ConfigurationErrorsAndBand) {
    EXPECT_THROW(makeEvolver("heat", makeScene("sphere,voxels=16")), ConfigError);
    EvolverParams p;
    p.halfWidthVoxels = 2;
    EXPECT_THROW(makeEvolver("iso", makeScene("sphere,voxels=16"), p), ConfigError);
    p = {};
    p.conductance = 0.0;
    EXPECT_THROW(makeEvolver("aniso", makeScene("sphere,voxels=16"), p), ConfigError);
    p = {};
    p.halfWidthVoxels = 5;
    auto e = makeEvolver("mcf", makeScene("sphere,voxels=16"), p);
    EXPECT_EQ(bandHalfWidthVoxels(e->grid()), 5);
    e->step(e->dt());
    EXPECT_EQ(bandHalfWidthVoxels(e->grid()), 5);
    for (const std::string& m : methodNames()) {
        auto f = makeEvolver(m, makeScene("sphere,voxels=16"));
        EXPECT_GE(f->halfWidthVoxels(), 3);
        EXPECT_GT(f->stableDt(), 0.0);
        EXPECT_EQ(f->name(), m);
    }
}

namespace {
/// Number of active voxels whose values differ between two level sets (and topology).
std::size_t differingVoxels(const openvdb::FloatGrid& a, const openvdb::FloatGrid& b) {
    if (a.activeVoxelCount() != b.activeVoxelCount()) return a.activeVoxelCount() + 1;
    auto acc = b.getConstAccessor();
    std::size_t differ = 0;
    for (auto it = a.cbeginValueOn(); it; ++it) {
        float v;
        differ += !acc.probeValue(it.getCoord(), v) || v != *it;
    }
    return differ;
}

/// Six steps of iso and aniso on `scene` with the default parameters and with `other`:
/// the same statistics and the same grid, bit for bit. Six steps include the renormalisation
/// after iteration 4 (in place), and the steps after it on the renormalised band.
void expectSameBits(const openvdb::FloatGrid& input, const EvolverParams& other) {
    for (const std::string& m : {std::string("iso"), std::string("aniso")}) {
        auto a = makeEvolver(m, input.deepCopy());
        auto b = makeEvolver(m, input.deepCopy(), other);
        for (int i = 0; i < 6; ++i) {
            const StepStats sa = a->step(a->dt()), sb = b->step(b->dt());
            EXPECT_EQ(sa.energy, sb.energy) << m;
            EXPECT_EQ(sa.rmsChangeVoxels, sb.rmsChangeVoxels) << m;
        }
        EXPECT_EQ(differingVoxels(a->grid(), b->grid()), 0u) << m;
    }
}
void expectSameBits(const std::string& scene, const EvolverParams& other) {
    expectSameBits(*makeScene(scene), other);
}
}  // namespace

TEST(Evolver, ThreadCountDoesNotChangeTheResult) {
    EvolverParams serial;
    serial.threaded = false;
    expectSameBits("csg,voxels=24,noise=0.5,seed=9", serial);
}

TEST(Evolver, VectorizedAndScalarNormalDiffusionGiveTheSameBits) {
    // The AVX2 kernel avoids FMA so that each rounding is the scalar one.
    if (!cpuHasAvx2Fma()) GTEST_SKIP() << "no AVX2 on this CPU: only the scalar kernel runs";
    EvolverParams scalar;
    scalar.vectorized = false;
    expectSameBits("csg,voxels=24,noise=0.5,seed=3", scalar);
    // phi 2.5 times as steep as a distance (the band not rebuilt before the first step):
    // then voxels within 1.5 voxels of the interface have face neighbours outside the inner
    // band, which the row kernels leave to the scalar code
    openvdb::FloatGrid::Ptr steep = makeScene("csg,voxels=24,noise=0.5,seed=3");
    for (auto it = steep->beginValueAll(); it; ++it) it.setValue(2.5f * *it);
    expectSameBits(*steep, scalar);
}

namespace {
/// min |phi| (voxels) over the band's edge: active voxels with an inactive face neighbour.
double nearestEdgeVoxel(const openvdb::FloatGrid& g) {
    auto acc = g.getConstAccessor();
    const double dx = g.voxelSize()[0];
    double nearest = 1e9;
    for (auto it = g.cbeginValueOn(); it; ++it) {
        bool edge = false;
        for (int a = 0; a < 3; ++a) {
            for (int s : {-1, 1}) {
                openvdb::Coord q = it.getCoord();
                q[a] += s;
                edge = edge || !acc.isValueOn(q);
            }
        }
        if (edge) nearest = std::min(nearest, std::abs(double(*it)) / dx);
    }
    return nearest;
}
}  // namespace

TEST(NarrowBand, NearestEdgeDistanceIsTheVoxelByVoxelMinimum) {
    // The mask-word computation against the voxel-by-voxel definition, on bands whose edges
    // cross leaf faces in every direction, with and without threads.
    for (const char* spec : {"sphere,voxels=24", "torus,voxels=32,noise=0.5,seed=3",
                             "csg,voxels=40,noise=0.3,seed=2"}) {
        openvdb::FloatGrid::Ptr g = makeScene(spec);
        for (int w : {3, 4}) {
            resizeBand(*g, w);
            const double dx = g->voxelSize()[0];
            for (bool threaded : {false, true}) {
                EXPECT_FLOAT_EQ(nearestEdgeDistance(*g, threaded) / dx, nearestEdgeVoxel(*g))
                    << spec << " W " << w << " threaded " << threaded;
            }
        }
    }
    // An active tile next to a leaf is active: the leaf's face towards it is not an edge.
    // A full leaf at [0, 8)^3 (0.5 everywhere, 0.125 at (7, 3, 3), inside its +x face) and an
    // active leaf-sized tile at [8, 16) x [0, 8)^2: every face voxel but those at x = 7 is an
    // edge (0.5); (7, 3, 3) would be the nearest if the tile were taken for inactive.
    openvdb::FloatGrid g(1.0f);
    g.tree().addTile(1, openvdb::Coord(8, 0, 0), 0.25f, true);
    auto acc = g.getAccessor();
    for (int x = 0; x < 8; ++x) {
        for (int y = 0; y < 8; ++y) {
            for (int z = 0; z < 8; ++z) acc.setValueOn(openvdb::Coord(x, y, z), 0.5f);
        }
    }
    acc.setValueOn(openvdb::Coord(7, 3, 3), 0.125f);
    ASSERT_NE(g.tree().probeConstLeaf(openvdb::Coord(0)), nullptr);
    EXPECT_EQ(nearestEdgeDistance(g, false), 0.5f);
    acc.setValueOff(openvdb::Coord(8, 3, 3), 1.0f);  // (turns the tile into a leaf)
    EXPECT_EQ(nearestEdgeDistance(g, false), 0.125f);
    openvdb::FloatGrid empty(1.0f);
    EXPECT_EQ(nearestEdgeDistance(empty, false), std::numeric_limits<float>::infinity());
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

namespace {
/// | |grad phi| - 1 | (central differences) at every active voxel with |phi| < within voxels.
std::vector<double> gradNormErrors(const openvdb::FloatGrid& g, double withinVoxels) {
    const double dx = g.voxelSize()[0];
    auto acc = g.getConstAccessor();
    std::vector<double> out;
    for (auto it = g.cbeginValueOn(); it; ++it) {
        if (!(std::abs(*it) < withinVoxels * dx)) continue;
        openvdb::Vec3d grad;
        for (int a = 0; a < 3; ++a) {
            openvdb::Coord m = it.getCoord(), q = it.getCoord();
            m[a] -= 1;
            q[a] += 1;
            grad[a] = (acc.getValue(q) - acc.getValue(m)) / (2.0 * dx);
        }
        out.push_back(std::abs(grad.length() - 1.0));
    }
    return out;
}
}  // namespace

TEST(NarrowBand, RenormSchemesParseAndEachRestoresADistance) {
    EXPECT_EQ(parseRenormScheme("hjweno5"), RenormScheme::Hjweno5);
    EXPECT_EQ(parseRenormScheme("second"), RenormScheme::Second);
    EXPECT_EQ(parseRenormScheme("first"), RenormScheme::First);
    for (RenormScheme s : {RenormScheme::Hjweno5, RenormScheme::Second, RenormScheme::First}) {
        EXPECT_EQ(parseRenormScheme(renormSchemeName(s)), s);
    }
    EXPECT_THROW(parseRenormScheme("weno3"), ConfigError);
    // Unset, the scheme and the normals' cadence are the method's defaults (iso: second-order
    // ENO, normals every 4th iteration; docs/benchmarks.md); set, they are honoured.
    for (const std::string& method : methodNames()) {
        EXPECT_EQ(defaultRenormScheme(method),
                  method == "iso" ? RenormScheme::Second : RenormScheme::Hjweno5) << method;
        EXPECT_EQ(defaultNormalEvery(method), method == "iso" ? 4 : 1) << method;
        const EvolverParams chosen = makeEvolver(method, makeScene("sphere,voxels=16"))->params();
        EXPECT_EQ(chosen.renormScheme, defaultRenormScheme(method)) << method;
        EXPECT_EQ(chosen.normalEvery, defaultNormalEvery(method)) << method;
        EvolverParams p;
        p.renormScheme = RenormScheme::First;
        p.normalEvery = 3;
        const EvolverParams given = makeEvolver(method, makeScene("sphere,voxels=16"), p)->params();
        EXPECT_EQ(given.renormScheme, RenormScheme::First) << method;
        EXPECT_EQ(given.normalEvery, 3) << method;
    }
    // Each scheme takes a distance stretched by 1.3 back towards |grad phi| = 1, and the
    // schemes are different computations (the grids differ).
    openvdb::FloatGrid::Ptr base = makeScene("sphere,voxels=32");
    resizeBand(*base, 4);
    for (auto it = base->beginValueOn(); it; ++it) it.setValue(*it * 1.3f);
    std::vector<openvdb::FloatGrid::Ptr> out;
    for (RenormScheme s : {RenormScheme::Hjweno5, RenormScheme::Second, RenormScheme::First}) {
        openvdb::FloatGrid::Ptr g = base->deepCopy();
        renormalizeInPlace(*g, 20, false, s);
        const std::vector<double> e = gradNormErrors(*g, 1.0);
        ASSERT_FALSE(e.empty());
        EXPECT_LT(*std::max_element(e.begin(), e.end()), 0.15) << renormSchemeName(s);
        out.push_back(g);
    }
    auto differ = [](const openvdb::FloatGrid& a, const openvdb::FloatGrid& b) {
        auto acc = b.getConstAccessor();
        for (auto it = a.cbeginValueOn(); it; ++it) {
            if (acc.getValue(it.getCoord()) != *it) return true;
        }
        return false;
    };
    EXPECT_TRUE(differ(*out[0], *out[1]));
    EXPECT_TRUE(differ(*out[1], *out[2]));
}

TEST(NarrowBand, RenormalizeInPlaceKeepsTheVoxelsAndRestoresADistance) {
    // A sphere's distance stretched by 1.3 (|grad phi| = 1.3): renormalising in place brings
    // |grad phi| back towards 1 on the same voxels, leaves the zero crossing where it was, and
    // keeps every value within +-background.
    openvdb::FloatGrid::Ptr phi = makeScene("sphere,voxels=32");
    resizeBand(*phi, 4);
    const double dx = phi->voxelSize()[0];
    for (auto it = phi->beginValueOn(); it; ++it) it.setValue(*it * 1.3f);
    const openvdb::FloatGrid::Ptr stretched = phi->deepCopy();
    renormalizeInPlace(*phi, 20, false);
    EXPECT_TRUE(phi->tree().hasSameTopology(stretched->tree()));
    auto gradError = [&](const openvdb::FloatGrid& g) {  // mean | |grad phi| - 1 | near phi = 0
        const std::vector<double> e = gradNormErrors(g, 2.0);
        double sum = 0.0;
        for (double v : e) sum += v;
        return sum / double(e.size());
    };
    EXPECT_GT(gradError(*stretched), 0.25);
    EXPECT_LT(gradError(*phi), 0.05);
    // The zero crossing stays: the mean radius of the interface moves by < 0.1 voxel.
    EXPECT_NEAR(meanRadius(*phi), meanRadius(*stretched), 0.1 * dx);
    const float bg = phi->background();
    for (auto it = phi->cbeginValueOn(); it; ++it) ASSERT_LE(std::abs(*it), bg);
    // The clamp keeps a NaN a NaN (so a run reports it as diverged, not a distance).
    const openvdb::Coord first = phi->cbeginValueOn().getCoord();
    phi->tree().setValueOn(first, std::numeric_limits<float>::quiet_NaN());
    renormalizeInPlace(*phi, 1, false);
    EXPECT_FALSE(allFinite(*phi));
}

namespace {
/// Every renormalisation case the bit-for-bit tests cover: each scheme, 1 and 3 iterations,
/// serial and threaded; `body(scheme, iterations, threaded, label)`.
template <class BodyT>
void forEachRenormCase(const std::string& scene, const BodyT& body) {
    for (RenormScheme scheme : {RenormScheme::Hjweno5, RenormScheme::Second, RenormScheme::First}) {
        for (int iterations : {1, 3}) {
            for (bool threaded : {false, true}) {
                body(scheme, iterations, threaded,
                     scene + " " + renormSchemeName(scheme) + " x" + std::to_string(iterations) +
                         (threaded ? " threaded" : " serial"));
            }
        }
    }
}
}  // namespace

TEST(NarrowBand, RenormalizeInPlaceIsTheTrackersNormalizeBitForBit) {
    // renormalizeInPlace reads the tracker's stencil from padded leaf copies instead of tree
    // accessors; the values must be exactly LevelSetTracker::normalize's (then the clamp), for
    // every scheme, 1 and 3 iterations, 1 and 2 threads. The scenes have leaves without
    // neighbours (the band's outer edge) and inside tiles next to leaves (read as the tile's
    // value), and phi a distance stretched by 1.3 so every voxel moves.
    for (const std::string scene : {"csg,voxels=40,noise=0.5,seed=3", "sphere,voxels=64"}) {
        openvdb::FloatGrid::Ptr phi = makeScene(scene);
        resizeBand(*phi, 4);
        for (auto it = phi->beginValueOn(); it; ++it) it.setValue(*it * 1.3f);
        ASSERT_GT(phi->tree().activeTileCount() + phi->tree().leafCount(), 0u);
        RenormScratch scratch;
        forEachRenormCase(scene, [&](RenormScheme scheme, int iterations, bool threaded,
                                     const std::string& what) {
            const auto ours = phi->deepCopy(), tracker = phi->deepCopy();
            renormalizeInPlace(*ours, iterations, threaded, scheme, &scratch);
            renormalizeInPlaceByTracker(*tracker, iterations, threaded, scheme);
            EXPECT_TRUE(ours->tree().hasSameTopology(phi->tree())) << what;
            EXPECT_EQ(differingVoxels(*ours, *tracker), 0u) << what;
            EXPECT_GT(differingVoxels(*ours, *phi), ours->activeVoxelCount() / 2) << what;
        });
    }
}

TEST(NarrowBand, RenormalizeIsTheTrackersTrackBitForBit) {
    // renormalize = LevelSetTracker::track (dilate, normalize, trim and prune) with the
    // normalize done in place: the same active voxels, the same values, the same inactive
    // values and leaves, for every scheme, 1 and 3 iterations, 1 and 2 threads. phi is
    // stretched by 1.3 (every voxel moves) and shifted by 0.6 voxel (the interface moves
    // towards one edge of the band: voxels enter on one side and are trimmed on the other).
    for (const std::string scene : {"csg,voxels=40,noise=0.5,seed=3", "torus,voxels=48"}) {
        openvdb::FloatGrid::Ptr phi = makeScene(scene);
        resizeBand(*phi, 4);
        const float shift = 0.6f * float(phi->voxelSize()[0]);
        for (auto it = phi->beginValueOn(); it; ++it) it.setValue(*it * 1.3f + shift);
        RenormScratch scratch;
        forEachRenormCase(scene, [&](RenormScheme scheme, int iterations, bool threaded,
                                     const std::string& what) {
            const auto ours = phi->deepCopy(), tracker = phi->deepCopy();
            renormalize(*ours, iterations, threaded, scheme, &scratch);
            renormalizeByTracker(*tracker, iterations, threaded, scheme);
            EXPECT_TRUE(ours->tree().hasSameTopology(tracker->tree())) << what;
            EXPECT_EQ(ours->tree().leafCount(), tracker->tree().leafCount()) << what;
            EXPECT_EQ(differingVoxels(*ours, *tracker), 0u) << what;
            // inactive values too (the trim's +-background, the dilation's untouched)
            std::size_t inactiveDiffer = 0;
            openvdb::tree::ValueAccessor<const openvdb::FloatTree> acc(tracker->tree());
            for (auto it = ours->tree().cbeginLeaf(); it; ++it) {
                for (auto v = it->cbeginValueOff(); v; ++v) {
                    const float t = acc.getValue(v.getCoord());
                    inactiveDiffer += std::memcmp(&t, &*v, sizeof t) != 0;
                }
            }
            EXPECT_EQ(inactiveDiffer, 0u) << what;
            // and the band did change: voxels entered and left
            EXPECT_FALSE(ours->tree().hasSameTopology(phi->tree())) << what;
        });
    }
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

TEST(Evolver, ARunContinuedFromItsGridRepeatsTheUninterruptedRun) {
    // The state of "iso"/"aniso" is phi alone, also between renormalisations: a new evolver
    // on a copy of the grid after iteration 4 (between the renormalisations after 3 and 6)
    // or after iteration 6 (right after one) continues bit for bit. The second also checks
    // that the uninterrupted evolver does not go on from a copy of phi it held before the
    // renormalisation (the new evolver reads phi afresh).
    // With normalEvery = 2 the resumes at iterations 4 and 6 fall on processing iterations,
    // as EvolverParams::normalEvery promises.
    for (const std::string& m : {std::string("iso"), std::string("aniso")}) for (int k : {1, 2}) {
        for (int at : {4, 6}) {
            EvolverParams p;
            p.renormEvery = 3;
            p.normalEvery = k;
            auto full = makeEvolver(m, makeScene("torus,voxels=32,noise=0.4,seed=8"), p);
            bool renormalisedLast = false;
            for (int i = 0; i < at; ++i) renormalisedLast = full->step(full->dt()).renormSeconds > 0.0;
            EXPECT_EQ(renormalisedLast, at == 6) << m;
            auto resumed = makeEvolver(m, full->grid().deepCopy(), p);
            resumed->resumeAt(full->iteration(), full->time());
            for (int i = 0; i < 4; ++i) {
                const StepStats a = full->step(full->dt()), b = resumed->step(resumed->dt());
                EXPECT_EQ(a.energy, b.energy) << m << " iteration " << a.iteration << " resumed at " << at;
                EXPECT_EQ(a.renormSeconds > 0.0, b.renormSeconds > 0.0) << m;
            }
            EXPECT_EQ(differingVoxels(full->grid(), resumed->grid()), 0u) << m << " resumed at " << at;
        }
    }
}

namespace {
/// Odd-even amplitude (voxels) of the zero crossing along x on the csg's top face z = 0.55,
/// on the row y = 0.3 between the box edge and the cylinder: mean of (-1)^i (z_i - mean z).
double topFaceRipple(const openvdb::FloatGrid& phi) {
    auto acc = phi.getConstAccessor();
    const openvdb::Coord c = openvdb::Coord::round(phi.worldToIndex(openvdb::Vec3d(-0.6, 0.3, 0.55)));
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
}  // namespace

TEST(AnisotropicFlow, DampsTheOddEvenRippleCentralDifferencesCannotSee) {
    // A +-0.1 voxel checkerboard along x on the clean csg: N0 and div N by central differences
    // do not see it. "aniso" adds g (kappa_c - div N0) and removes it; "iso" (without that term)
    // keeps it.
    auto rippled = [] {
        openvdb::FloatGrid::Ptr g = makeScene("csg,voxels=40");
        const float a = 0.1f * float(g->voxelSize()[0]);
        for (auto it = g->beginValueOn(); it; ++it) it.setValue(*it + (it.getCoord().x() % 2 ? a : -a));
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
    EXPECT_GT(after[0], 0.5 * before) << "iso has no odd-even damping (README, Methods)";
}
