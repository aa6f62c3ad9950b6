// SPDX-License-Identifier: Apache-2.0
/// The evolver interface and the driver loop: mean-curvature flow against its analytic law,
/// the fourth-order flow's stability bound, failure statuses, stop rules, configuration
/// errors, the methods' defaults, and a run resumed from its grid. The normal-map flows'
/// own tests: test_normal_diffusion_flow.cc. Small grids (16-48 voxels).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include "curvature/util/error.h"
#include "levelset/evolver.h"
#include "levelset/narrow_band.h"
#include "levelset/scenes.h"
#include "levelset_test_support.h"

using namespace curvflow;
using namespace curvflow::levelset;
using curvflow::levelset::test::differingVoxels;
using curvflow::levelset::test::meanRadius;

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
    grid->tree().setValue(grid->cbeginValueOn().getCoord(),
                          std::numeric_limits<float>::quiet_NaN());
    for (const std::string& m : methodNames()) {
        auto e = makeEvolver(m, grid->deepCopy());
        int calls = 0;
        const RunResult r =
            run(*e, StopRules{}, [&](const openvdb::FloatGrid&, const StepStats& s) {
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

TEST(Evolver, MethodDefaultsUnlessSet) {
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
            for (int i = 0; i < at; ++i)
                renormalisedLast = full->step(full->dt()).renormSeconds > 0.0;
            EXPECT_EQ(renormalisedLast, at == 6) << m;
            auto resumed = makeEvolver(m, full->grid().deepCopy(), p);
            resumed->resumeAt(full->iteration(), full->time());
            for (int i = 0; i < 4; ++i) {
                const StepStats a = full->step(full->dt()), b = resumed->step(resumed->dt());
                EXPECT_EQ(a.energy, b.energy)
                    << m << " iteration " << a.iteration << " resumed at " << at;
                EXPECT_EQ(a.renormSeconds > 0.0, b.renormSeconds > 0.0) << m;
            }
            EXPECT_EQ(differingVoxels(full->grid(), resumed->grid()), 0u)
                << m << " resumed at " << at;
        }
    }
}
