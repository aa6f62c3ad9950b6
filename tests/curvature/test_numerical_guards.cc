// SPDX-License-Identifier: Apache-2.0
/// @file tests/curvature/test_numerical_guards.cc
/// @brief Numerical guards (issue 8) not covered elsewhere: a degenerate Hessian (a plane, a
/// linear ramp) gives curvatures of exactly 0 with orthonormal principal frames and no NaN;
/// probes near (not only at) a critical point report kSmallGradient and stay finite. (The
/// constant field is in test_probe.cc, the evolver past its bound in test_evolver.cc.)
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "curvature/fields.h"
#include "curvature/kernel.h"
#include "curvature/measure.h"
#include "curvature/probe.h"

using namespace curvflow::curvature;

namespace {

const MeasureSet& allMeasures() {
    static const MeasureSet s = MeasureSet::parse(
        "value,gradient,gradmag,normal,hessian,geomtensor,k1,k2,mean,gauss,total,flowline,kv,"
        "ndotv,dir1,dir2,shapeindex,curvedness");
    return s;
}

void expectOrthonormalFrame(const MeasureValues& m) {
    const Eigen::Vector3d n = m.vec(Measure::Normal), d1 = m.vec(Measure::Dir1),
                          d2 = m.vec(Measure::Dir2);
    EXPECT_NEAR(n.norm(), 1.0, 1e-12);
    EXPECT_NEAR(d1.norm(), 1.0, 1e-12);
    EXPECT_NEAR(d2.norm(), 1.0, 1e-12);
    EXPECT_NEAR(n.dot(d1), 0.0, 1e-12);
    EXPECT_NEAR(n.dot(d2), 0.0, 1e-12);
    EXPECT_NEAR(d1.dot(d2), 0.0, 1e-12);
}

}  // namespace

TEST(NumericalGuards, PlaneHasZeroCurvatureAndAnOrthonormalFrame) {
    // exact derivatives of f = a . x: H = 0 exactly
    Sample s;
    s.value = 0.25;
    s.gradient = Eigen::Vector3d(0.3, -0.2, 0.7);
    for (Inside inside : {Inside::Lower, Inside::Higher}) {
        const MeasureValues m = evaluate(s, allMeasures(), inside, Eigen::Vector3d(1, 1, 0));
        EXPECT_EQ(m.flags, kProbeOk);
        for (double v : m.v) EXPECT_TRUE(std::isfinite(v));
        for (Measure k : {Measure::K1, Measure::K2, Measure::Mean, Measure::Gauss, Measure::Total,
                          Measure::Flowline, Measure::View, Measure::Curvedness}) {
            EXPECT_EQ(m[k], 0.0) << name(k);
        }
        expectOrthonormalFrame(m);
    }
}

TEST(NumericalGuards, ProbedLinearRampOnARotatedGridHasZeroCurvature) {
    // a ramp sampled on a rotated, anisotropic grid and probed with every cubic filter set:
    // the Hessian is zero up to float storage, the curvatures vanish, the frame stays
    // orthonormal, nothing is NaN
    Polynomial ramp;
    ramp.coef(1, 0, 0) = 0.3;
    ramp.coef(0, 1, 0) = -0.2;
    ramp.coef(0, 0, 1) = 0.7;
    const openvdb::FloatGrid::Ptr g = sampleFieldOnBox(ramp, 20, Eigen::Vector3d::Constant(-1),
                                                       Eigen::Vector3d::Constant(1));
    for (const char* filters : {"bspline3", "catmull-rom", "ctmr-bspline3"}) {
        ProbeT<4> p(*g, FilterSet::fromSpec(filters));
        for (const Eigen::Vector3d& x : {Eigen::Vector3d(0.1, 0.2, -0.3), Eigen::Vector3d(0, 0, 0)}) {
            const Sample s = p.atWorld(x, Need::Hessian);
            EXPECT_EQ(s.flags, kProbeOk);
            EXPECT_LT(s.hessian.norm(), 1e-4) << filters;
            const MeasureValues m = evaluate(s, allMeasures(), Inside::Lower);
            for (double v : m.v) EXPECT_TRUE(std::isfinite(v));
            for (Measure k : {Measure::K1, Measure::K2, Measure::Mean, Measure::Total}) {
                EXPECT_LT(std::abs(m[k]), 1e-3) << filters << " " << name(k);
            }
            expectOrthonormalFrame(m);
        }
    }
}

TEST(NumericalGuards, UmbilicHessianKeepsAnOrthonormalFrame) {
    // a sphere's Hessian has a repeated eigenvalue: any tangent frame is right, it must
    // still be orthonormal and finite
    Sample s;
    s.gradient = Eigen::Vector3d(0, 0, 2);
    s.hessian = 2.0 * Eigen::Matrix3d::Identity();
    const MeasureValues m = evaluate(s, allMeasures(), Inside::Lower);
    for (double v : m.v) EXPECT_TRUE(std::isfinite(v));
    EXPECT_NEAR(m[Measure::K1], m[Measure::K2], 1e-12);
    expectOrthonormalFrame(m);
}

TEST(NumericalGuards, NearACriticalPointTheProbeFlagsAndStaysFinite) {
    // f = x^2 + y^2 - z^2 has |g| = 0 at the origin and |g| = 2|x| near it
    Polynomial saddle;
    saddle.coef(2, 0, 0) = 1;
    saddle.coef(0, 2, 0) = 1;
    saddle.coef(0, 0, 2) = -1;
    const openvdb::FloatGrid::Ptr g = sampleFieldOnBox(saddle, 21, Eigen::Vector3d::Constant(-1),
                                                       Eigen::Vector3d::Constant(1));
    ProbeT<4> p(*g, FilterSet::fromSpec("bspline3"));
    p.setGradientThreshold(1e-6);
    for (double eps : {0.0, 1e-12, 1e-9, 1e-8}) {
        const Sample s = p.atWorld(Eigen::Vector3d(eps, -eps, eps), Need::Hessian);
        EXPECT_TRUE(std::isfinite(s.value) && s.gradient.allFinite() && s.hessian.allFinite());
        EXPECT_NE(s.flags & kSmallGradient, 0u) << eps << " |g| " << s.gradient.norm();
        EvaluateOptions opt;
        opt.gradientThreshold = 1e-6;
        const MeasureValues m = evaluate(s, allMeasures(), Inside::Lower, {0, 0, 1}, opt);
        EXPECT_NE(m.flags & kSmallGradient, 0u);
        for (double v : m.v) EXPECT_TRUE(std::isfinite(v)) << eps;
        EXPECT_EQ(m[Measure::K1], 0.0);
        EXPECT_EQ(m.vec(Measure::Normal), Eigen::Vector3d::Zero());
    }
    // far enough from the critical point the gradient is resolved and the flag is off
    const Sample s = p.atWorld(Eigen::Vector3d(0.2, 0.1, 0.05), Need::Hessian);
    EXPECT_EQ(s.flags & kSmallGradient, 0u);
    EXPECT_NEAR(s.gradient[0], 0.4, 1e-4);
}
