// SPDX-License-Identifier: Apache-2.0
/// @file tests/curvature/test_geometry.cc
/// @brief curvatureFromDerivatives and friends against the torus's closed-form curvatures, and
/// agreement with evaluate() (the two code paths share DESIGN.md's formulas).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "curvature/fields.h"
#include "curvature/geometry.h"
#include "curvature/measure.h"

using namespace curvflow::curvature;

TEST(Geometry, TorusPrincipalCurvaturesDirectionsAndEvaluateAgree) {
    const Eigen::Vector3d axis = Eigen::Vector3d(0.2, -0.1, 1.0).normalized();
    const TorusSdf torus(Eigen::Vector3d(0.05, 0, 0), axis, 0.5, 0.2);
    std::mt19937 rng(4);
    std::uniform_real_distribution<double> u(-0.8, 0.8);
    MeasureSet set = MeasureSet::parse("k1,k2,mean,gauss,total,flowline,shapeindex,curvedness,dir1,dir2,kv");
    int tested = 0;
    for (int i = 0; i < 200 && tested < 40; ++i) {
        const Eigen::Vector3d x(u(rng), u(rng), u(rng));
        const FieldSample f = torus.eval(x);
        if (std::abs(f.value) > 0.15) continue;
        ++tested;
        double k1, k2;
        torus.curvatures(x, k1, k2);
        CurvatureOptions opt;
        opt.flowline = true;
        const Curvature c = curvatureFromDerivatives(f.gradient, f.hessian, Inside::Lower, opt);
        ASSERT_TRUE(c.valid);
        EXPECT_NEAR(c.k1, k1, 1e-10 * std::max(1.0, std::abs(k1)));
        EXPECT_NEAR(c.k2, k2, 1e-10 * std::max(1.0, std::abs(k2)));
        EXPECT_NEAR(c.kFlow, 0.0, 1e-10);
        EXPECT_NEAR(c.total(), std::sqrt(k1 * k1 + k2 * k2), 1e-9);
        // principal directions: unit, tangent, orthogonal, G d = k d
        Eigen::Vector3d d1, d2;
        principalDirections(c, d1, d2);
        EXPECT_NEAR(d1.norm(), 1.0, 1e-12);
        EXPECT_NEAR(d1.dot(c.normal), 0.0, 1e-10);
        EXPECT_NEAR(d1.dot(d2), 0.0, 1e-10);
        EXPECT_LT((c.geometryTensor * d1 - k1 * d1).norm(), 1e-9 * std::max(1.0, std::abs(k1)));
        EXPECT_LT((c.geometryTensor * d2 - k2 * d2).norm(), 1e-9 * std::max(1.0, std::abs(k2)));
        // Euler: the view curvature along d1 rotated by theta in the tangent plane
        const double th = 0.4;
        EXPECT_NEAR(viewCurvature(c, std::cos(th) * d1 + std::sin(th) * d2 + 0.3 * c.normal),
                    k1 * std::cos(th) * std::cos(th) + k2 * std::sin(th) * std::sin(th), 1e-9);
        EXPECT_EQ(viewCurvature(c, c.normal), 0.0);  // undefined along n: 0, not NaN
        // evaluate() gives the same numbers
        Sample s;
        s.gradient = f.gradient;
        s.hessian = f.hessian;
        const MeasureValues m = evaluate(s, set, Inside::Lower, d1);
        EXPECT_NEAR(m[Measure::K1], c.k1, 1e-12);
        EXPECT_NEAR(m[Measure::K2], c.k2, 1e-12);
        EXPECT_NEAR(m[Measure::ShapeIndex], c.shapeIndex(), 1e-12);
        EXPECT_NEAR(m[Measure::Curvedness], c.curvedness(), 1e-12);
        EXPECT_NEAR(m[Measure::View], k1, 1e-9);
        EXPECT_NEAR(std::abs(m.vec(Measure::Dir1).dot(d1)), 1.0, 1e-9);
    }
    EXPECT_GE(tested, 20);
}

TEST(Geometry, UndefinedWhereTheGradientVanishes) {
    const Curvature c = curvatureFromDerivatives(Eigen::Vector3d::Zero(), Eigen::Matrix3d::Identity(),
                                                 Inside::Lower);
    EXPECT_FALSE(c.valid);
    EXPECT_EQ(c.k1, 0.0);
    EXPECT_EQ(c.k2, 0.0);
    Eigen::Vector3d d1, d2;
    principalDirections(c, d1, d2);
    EXPECT_EQ(d1, Eigen::Vector3d::Zero());
    EXPECT_EQ(viewCurvature(c, Eigen::Vector3d::UnitX()), 0.0);
    EXPECT_EQ(Curvature{}.shapeIndex(), 0.0);  // flat: 0, not NaN
}
