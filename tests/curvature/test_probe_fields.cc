// SPDX-License-Identifier: Apache-2.0
/// @file tests/curvature/test_probe_fields.cc
/// @brief The analytic oracles themselves: every field's gradient and Hessian agree with
/// central differences of its value; the sampler puts values where the transform says and
/// builds proper narrow bands.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <random>

#include "curvature/fields.h"

using namespace curvflow::curvature;

namespace {

void checkDerivatives(const Field& f, const Eigen::Vector3d& x, double tolG, double tolH,
                      double h = 1e-4) {
    const FieldSample s = f.eval(x);
    EXPECT_NEAR(s.value, f.value(x), 1e-13 * std::max(1.0, std::abs(s.value)));
    for (int a = 0; a < 3; ++a) {
        const Eigen::Vector3d e = Eigen::Vector3d::Unit(a) * h;
        const double fd = (f.value(x + e) - f.value(x - e)) / (2 * h);
        EXPECT_NEAR(s.gradient[a], fd, tolG * std::max(1.0, std::abs(fd))) << f.name() << " axis " << a;
        const FieldSample sp = f.eval(x + e), sm = f.eval(x - e);
        for (int b = 0; b < 3; ++b) {
            const double fdH = (sp.gradient[b] - sm.gradient[b]) / (2 * h);
            EXPECT_NEAR(s.hessian(a, b), fdH, tolH * std::max(1.0, std::abs(fdH)))
                << f.name() << " H(" << a << "," << b << ") at " << x.transpose();
        }
    }
    EXPECT_LT((s.hessian - s.hessian.transpose()).norm(), 1e-12);
}

}  // namespace

TEST(Fields, DerivativesMatchCentralDifferences) {
    const MarschnerLobb ml;
    const SphereSdf sphere(Eigen::Vector3d(0.1, 0.2, -0.1), 0.5);
    const CylinderSdf cyl(Eigen::Vector3d(0.1, 0, 0), Eigen::Vector3d(1, -1, 0.5), 0.3);
    const TorusSdf torus(Eigen::Vector3d(0, 0.1, 0), Eigen::Vector3d(0.3, 0.1, 1), 0.5, 0.2);
    const EllipsoidImplicit ell(Eigen::Vector3d(0.1, 0, 0), Eigen::Vector3d(0.8, 0.5, 0.3));
    const Polynomial poly = Polynomial::random(4, 7);
    EXPECT_EQ(poly.degree(), 4);
    std::mt19937 rng(1);
    std::uniform_real_distribution<double> u(-0.9, 0.9);
    for (int i = 0; i < 30; ++i) {
        const Eigen::Vector3d x(u(rng), u(rng), u(rng));
        checkDerivatives(ml, x, 1e-6, 1e-5, 1e-5);  // high frequencies: small step
        checkDerivatives(sphere, x, 1e-6, 1e-5);
        checkDerivatives(cyl, x, 1e-6, 1e-5);
        checkDerivatives(torus, x, 1e-6, 1e-5);
        checkDerivatives(ell, x, 1e-6, 1e-5);
        checkDerivatives(poly, x, 1e-6, 1e-5);
    }
    // Marschner–Lobb on its axis (r = 0: the isotropic limit of the radial Hessian)
    checkDerivatives(ml, Eigen::Vector3d(0, 0, 0.3), 1e-6, 1e-5, 1e-5);
    checkDerivatives(ml, Eigen::Vector3d(1e-9, 0, 0.3), 1e-6, 1e-5, 1e-5);
    // rho(0,0,0) = (1 + a (1 + cos(2 pi fM))) / (2 (1 + a)) = 1.5/2.5
    EXPECT_NEAR(ml.value(Eigen::Vector3d::Zero()), 0.6, 1e-15);
    EXPECT_NEAR(ml.value(Eigen::Vector3d(0, 0, 1)), (0.0 + 0.25 * 2) / 2.5, 1e-15);
}

TEST(Fields, ClosedFormCurvaturesAreTheFieldsOwn) {
    // Ellipsoid: a sphere of radius 0.5 gives mean 2, Gaussian 4; an ellipsoid's apex (a,0,0)
    // has principal curvatures a/b^2 and a/c^2.
    const EllipsoidImplicit sph(Eigen::Vector3d::Zero(), Eigen::Vector3d::Constant(0.5));
    double mean, gauss;
    sph.surfaceCurvatures(Eigen::Vector3d(0.3, 0.4, 0.0), mean, gauss);
    EXPECT_NEAR(mean, 2.0, 1e-12);
    EXPECT_NEAR(gauss, 4.0, 1e-12);
    const EllipsoidImplicit ell(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.8, 0.5, 0.3));
    ell.surfaceCurvatures(Eigen::Vector3d(0.8, 0, 0), mean, gauss);
    EXPECT_NEAR(gauss, (0.8 / 0.25) * (0.8 / 0.09), 1e-10);
    EXPECT_NEAR(mean, 0.5 * (0.8 / 0.25 + 0.8 / 0.09), 1e-10);
    // torus: outer equator k = 1/r and 1/(R + r); inner equator 1/r and -1/(R - r)
    const TorusSdf torus(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 0.5, 0.2);
    double k1, k2;
    torus.curvatures(Eigen::Vector3d(0.7, 0, 0), k1, k2);
    EXPECT_NEAR(k1, 5.0, 1e-12);
    EXPECT_NEAR(k2, 1.0 / 0.7, 1e-12);
    torus.curvatures(Eigen::Vector3d(0, 0.3, 0), k1, k2);
    EXPECT_NEAR(k1, 5.0, 1e-12);
    EXPECT_NEAR(k2, -1.0 / 0.3, 1e-12);
}

TEST(Fields, SamplerPlacesValuesByTheTransformAndBuildsBands) {
    const Eigen::Matrix3d A =
        Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY()).toRotationMatrix() *
        Eigen::Vector3d(0.1, 0.12, 0.15).asDiagonal();
    const openvdb::math::Transform::Ptr xf = makeTransform(A, Eigen::Vector3d(0.3, -0.2, 0.1));
    const Polynomial poly = Polynomial::random(3, 2);
    const openvdb::CoordBBox box(openvdb::Coord(-5, -9, 3), openvdb::Coord(12, 4, 20));
    const openvdb::FloatGrid::Ptr g = sampleField(poly, *xf, box);
    EXPECT_EQ(g->activeVoxelCount(), box.volume());
    EXPECT_EQ(g->evalActiveVoxelBoundingBox(), box);
    for (const openvdb::Coord c : {openvdb::Coord(-5, -9, 3), openvdb::Coord(12, 4, 20),
                                   openvdb::Coord(0, 0, 7)}) {
        const Eigen::Vector3d w = A * Eigen::Vector3d(c[0], c[1], c[2]) + Eigen::Vector3d(0.3, -0.2, 0.1);
        EXPECT_FLOAT_EQ(g->tree().getValue(c), static_cast<float>(poly.value(w)));
    }
    // ML 41^3 on [-1, 1]^3: spacing 0.05, node-centred
    const openvdb::FloatGrid::Ptr ml = sampleFieldOnBox(MarschnerLobb(), 41, Eigen::Vector3d::Constant(-1),
                                                        Eigen::Vector3d::Constant(1));
    EXPECT_EQ(ml->activeVoxelCount(), 41u * 41u * 41u);
    EXPECT_NEAR(ml->voxelSize()[0], 0.05, 1e-15);
    EXPECT_FLOAT_EQ(ml->tree().getValue(openvdb::Coord(20, 20, 20)), 0.6f);
    // narrow band: active exactly where |phi| <= w; inside reads -w, outside +w
    SampleOptions opt;
    opt.bandWidth = 0.1;
    const SphereSdf sphere(Eigen::Vector3d::Zero(), 0.5);
    const openvdb::FloatGrid::Ptr band = sampleFieldOnBox(sphere, 41, Eigen::Vector3d::Constant(-1),
                                                          Eigen::Vector3d::Constant(1), opt);
    std::size_t expected = 0;
    for (int i = 0; i < 41; ++i)
        for (int j = 0; j < 41; ++j)
            for (int k = 0; k < 41; ++k) {
                const double phi = std::sqrt(std::pow(-1 + 0.05 * i, 2) + std::pow(-1 + 0.05 * j, 2) +
                                             std::pow(-1 + 0.05 * k, 2)) - 0.5;
                if (std::abs(phi) <= 0.1) ++expected;
            }
    EXPECT_NEAR(static_cast<double>(band->activeVoxelCount()), static_cast<double>(expected), 4.0);
    EXPECT_FLOAT_EQ(band->tree().getValue(openvdb::Coord(20, 20, 20)), -0.1f);
    EXPECT_FLOAT_EQ(band->tree().getValue(openvdb::Coord(0, 0, 0)), 0.1f);
    EXPECT_FLOAT_EQ(band->background(), 0.1f);
}
