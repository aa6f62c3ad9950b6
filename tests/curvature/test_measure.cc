// SPDX-License-Identifier: Apache-2.0
/// @file tests/curvature/test_measure.cc
/// @brief The measure table (names, aliases, columns, closure over prerequisites) and
/// evaluate() on exact derivatives: every measure against closed forms, sign conventions.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <set>
#include <vector>

#include "curvature/fields.h"
#include "curvature/measure.h"
#include "curvature/probe_batch.h"
#include "curvature/util/error.h"

using namespace curvflow;
using namespace curvflow::curvature;

namespace {
Sample exactSample(const Field& f, const Eigen::Vector3d& x) {
    const FieldSample s = f.eval(x);
    Sample out;
    out.value = s.value;
    out.gradient = s.gradient;
    out.hessian = s.hessian;
    return out;
}
MeasureSet all() {
    MeasureSet s;
    for (int i = 0; i < kMeasureCount; ++i) s.add(static_cast<Measure>(i));
    return s;
}
}  // namespace

TEST(Measure, NamesRoundTripAndColumnsMatchComponents) {
    std::set<std::string> names;
    int offset = 0;
    for (int i = 0; i < kMeasureCount; ++i) {
        const Measure m = static_cast<Measure>(i);
        const std::string n(name(m));
        EXPECT_TRUE(names.insert(n).second) << "duplicate name " << n;
        ASSERT_TRUE(measureFromName(n).has_value()) << n;
        EXPECT_EQ(*measureFromName(n), m);
        EXPECT_EQ(parseMeasure(n), m);
        EXPECT_EQ(static_cast<int>(columnNames(m).size()), componentCount(m));
        EXPECT_EQ(componentOffset(m), offset);
        offset += componentCount(m);
        // a measure set asking for m contains m and needs at least m's own order
        MeasureSet s;
        s.add(m);
        EXPECT_TRUE(s.contains(m));
        EXPECT_TRUE(s.asked(m));
        EXPECT_GE(static_cast<int>(s.maxNeed()), static_cast<int>(need(m)));
    }
    EXPECT_EQ(offset, kMeasureComponents);
    EXPECT_EQ(measureNames().size(), static_cast<std::size_t>(kMeasureCount));
    EXPECT_EQ(columnNames(Measure::Hessian)[1], "hessian_xy");
    EXPECT_EQ(columnNames(Measure::Normal)[2], "normal_z");
    // aliases used by scripts and Teem users
    EXPECT_EQ(parseMeasure("gaussian"), Measure::Gauss);
    EXPECT_EQ(parseMeasure("meancurv"), Measure::Mean);
    EXPECT_EQ(parseMeasure("view"), Measure::View);
    EXPECT_EQ(parseMeasure("si"), Measure::ShapeIndex);
    try {
        parseMeasure("curliness");
        ADD_FAILURE();
    } catch (const ConfigError& e) {
        EXPECT_NE(std::string(e.what()).find("curliness"), std::string::npos);
        EXPECT_NE(std::string(e.what()).find("flowline"), std::string::npos);  // lists names
    }
    EXPECT_THROW(MeasureSet::parse(""), ConfigError);
    EXPECT_THROW(MeasureSet::parse("k1,nope"), ConfigError);
}

TEST(Measure, SetsCloseOverPrerequisitesAndComputeOnlyWhatIsAsked) {
    const MeasureSet k1 = MeasureSet::parse("k1");
    for (Measure m : {Measure::GeometryTensor, Measure::Normal, Measure::GradMag, Measure::Gradient,
                      Measure::Hessian}) {
        EXPECT_TRUE(k1.contains(m)) << name(m);
    }
    EXPECT_FALSE(k1.contains(Measure::Mean));
    EXPECT_FALSE(k1.contains(Measure::Value));
    EXPECT_EQ(k1.maxNeed(), Need::Hessian);
    EXPECT_EQ(MeasureSet::parse("value").maxNeed(), Need::Value);
    EXPECT_EQ(MeasureSet::parse("normal, gradmag").maxNeed(), Need::Gradient);
    EXPECT_TRUE(MeasureSet::parse("kv").needsView());
    EXPECT_FALSE(MeasureSet::parse("k1").needsView());
    const MeasureSet list = MeasureSet::parse("mean,k1,mean,gauss");
    ASSERT_EQ(list.askedList().size(), 3u);
    EXPECT_EQ(list.askedList()[0], Measure::Mean);
    // only what is asked: asking mean leaves Gaussian and flowline zero
    const SphereSdf sphere(Eigen::Vector3d::Zero(), 0.5);
    const MeasureValues v = evaluate(exactSample(sphere, Eigen::Vector3d(0.5, 0.2, 0.1)),
                                     MeasureSet::parse("mean"), Inside::Lower);
    EXPECT_GT(v[Measure::Mean], 0.0);
    EXPECT_EQ(v[Measure::Gauss], 0.0);
    EXPECT_EQ(v[Measure::Flowline], 0.0);
}

TEST(Measure, EveryMeasureOnExactDerivatives) {
    // Sphere SDF, radius 0.5, evaluated on the level set through x (radius |x|)
    const SphereSdf sphere(Eigen::Vector3d::Zero(), 0.5);
    const Eigen::Vector3d x(0.3, -0.4, 0.2);
    const double r = x.norm();
    const Eigen::Vector3d view(0.2, 1.0, -0.3);
    const MeasureValues s = evaluate(exactSample(sphere, x), all(), Inside::Lower, view);
    EXPECT_EQ(s.flags, 0u);
    EXPECT_NEAR(s[Measure::Value], r - 0.5, 1e-15);
    EXPECT_NEAR(s[Measure::GradMag], 1.0, 1e-15);
    EXPECT_LT((s.vec(Measure::Normal) - x / r).norm(), 1e-15);  // outward
    EXPECT_NEAR(s[Measure::K1], 1 / r, 1e-12);
    EXPECT_NEAR(s[Measure::K2], 1 / r, 1e-12);
    EXPECT_NEAR(s[Measure::Mean], 1 / r, 1e-12);
    EXPECT_NEAR(s[Measure::Gauss], 1 / (r * r), 1e-11);
    EXPECT_NEAR(s[Measure::Total], std::sqrt(2.0) / r, 1e-12);
    EXPECT_NEAR(s[Measure::Curvedness], 1 / r, 1e-12);
    EXPECT_NEAR(s[Measure::ShapeIndex], 1.0, 1e-12);
    EXPECT_NEAR(s[Measure::Flowline], 0.0, 1e-12);  // SDF: normals are straight lines
    EXPECT_NEAR(s[Measure::View], 1 / r, 1e-12);
    EXPECT_NEAR(s[Measure::NdotV], (x / r).dot(view.normalized()), 1e-15);
    // geometry tensor: G = P/r, trace 2/r
    const double* G = s.components(Measure::GeometryTensor);
    EXPECT_NEAR(G[0] + G[3] + G[5], 2 / r, 1e-12);

    // Cylinder r0 = 0.4 about z: k1 = 1/d, k2 = 0, dir1 around, dir2 along the axis
    const CylinderSdf cyl(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 0.4);
    const Eigen::Vector3d y(0.3, 0.4, 0.7);  // d = 0.5
    const MeasureValues c = evaluate(exactSample(cyl, y), all(), Inside::Lower,
                                     Eigen::Vector3d(0, 0, 1));
    EXPECT_NEAR(c[Measure::K1], 2.0, 1e-12);
    EXPECT_NEAR(c[Measure::K2], 0.0, 1e-12);
    EXPECT_NEAR(c[Measure::Mean], 1.0, 1e-12);
    EXPECT_NEAR(c[Measure::Gauss], 0.0, 1e-12);
    EXPECT_NEAR(c[Measure::ShapeIndex], 0.5, 1e-12);
    EXPECT_NEAR(c[Measure::View], 0.0, 1e-12);  // looking along the axis
    EXPECT_NEAR(std::abs(c.vec(Measure::Dir2).dot(Eigen::Vector3d::UnitZ())), 1.0, 1e-12);
    EXPECT_NEAR(std::abs(c.vec(Measure::Dir1).dot(Eigen::Vector3d(-0.8, 0.6, 0))), 1.0, 1e-12);
    // kv: the normal curvature of the projected view direction (Euler: k1 cos^2 + k2 sin^2)
    const Eigen::Vector3d tangent1(-0.8, 0.6, 0), axis(0, 0, 1), n(0.6, 0.8, 0);
    const Eigen::Vector3d v2 = std::cos(0.3) * tangent1 + std::sin(0.3) * axis + 0.7 * n;
    const MeasureValues c2 = evaluate(exactSample(cyl, y), MeasureSet::parse("kv"), Inside::Lower, v2);
    EXPECT_NEAR(c2[Measure::View], 2.0 * std::pow(std::cos(0.3), 2), 1e-12);

    // Ellipsoid (implicit, not a distance): mean and Gaussian from the closed forms
    const EllipsoidImplicit ell(Eigen::Vector3d(0.05, 0, 0), Eigen::Vector3d(0.8, 0.5, 0.3));
    const Eigen::Vector3d dir = Eigen::Vector3d(0.3, -0.5, 0.6).normalized();
    // point on the surface along dir: t^2 sum (d_i/a_i)^2 = 1
    const double t = 1.0 / std::sqrt(std::pow(dir[0] / 0.8, 2) + std::pow(dir[1] / 0.5, 2) +
                                     std::pow(dir[2] / 0.3, 2));
    const Eigen::Vector3d p = Eigen::Vector3d(0.05, 0, 0) + t * dir;
    double mean, gauss;
    ell.surfaceCurvatures(p, mean, gauss);
    const MeasureValues e = evaluate(exactSample(ell, p), all(), Inside::Lower);
    EXPECT_NEAR(e[Measure::Mean], mean, 1e-10 * mean);
    EXPECT_NEAR(e[Measure::Gauss], gauss, 1e-10 * gauss);
    EXPECT_GT(e[Measure::Flowline], 0.0);  // not a distance field: flowlines bend

    // Flowline curvature: the angle field atan2(y, x) has circular gradient lines of radius
    // rho about z (kf = 1/rho) and flat isosurfaces (half planes: k1 = k2 = 0).
    const double X = 0.6, Y = 0.8, R2 = 1.0;
    Sample ang;
    ang.value = std::atan2(Y, X);
    ang.gradient = Eigen::Vector3d(-Y / R2, X / R2, 0.0);
    ang.hessian << 2 * X * Y / (R2 * R2), (Y * Y - X * X) / (R2 * R2), 0, (Y * Y - X * X) / (R2 * R2),
        -2 * X * Y / (R2 * R2), 0, 0, 0, 0;
    const MeasureValues a = evaluate(ang, all(), Inside::Lower);
    EXPECT_NEAR(a[Measure::Flowline], 1.0, 1e-12);
    EXPECT_NEAR(a[Measure::K1], 0.0, 1e-12);
    EXPECT_NEAR(a[Measure::K2], 0.0, 1e-12);
}

TEST(Measure, SignConventions) {
    // SDF (negative inside) with Inside::Lower: convex positive, normal outward
    const SphereSdf sphere(Eigen::Vector3d::Zero(), 0.5);
    const Eigen::Vector3d x(0.5, 0, 0);
    const MeasureSet set = MeasureSet::parse("k1,k2,normal,mean");
    const MeasureValues lower = evaluate(exactSample(sphere, x), set, Inside::Lower);
    EXPECT_NEAR(lower[Measure::K1], 2.0, 1e-12);
    EXPECT_NEAR(lower[Measure::K2], 2.0, 1e-12);
    EXPECT_NEAR(lower.vec(Measure::Normal)[0], 1.0, 1e-15);
    // CT-like: the same ball with HIGHER values inside (f = -phi), Inside::Higher: the same
    // curvature and the same outward normal
    Sample ct = exactSample(sphere, x);
    ct.value = -ct.value;
    ct.gradient = -ct.gradient;
    ct.hessian = -ct.hessian;
    const MeasureValues higher = evaluate(ct, set, Inside::Higher);
    EXPECT_NEAR(higher[Measure::K1], 2.0, 1e-12);
    EXPECT_NEAR(higher[Measure::K2], 2.0, 1e-12);
    EXPECT_NEAR(higher.vec(Measure::Normal)[0], 1.0, 1e-15);
    // the wrong convention flips everything: k = -1/r, normal inward
    const MeasureValues wrong = evaluate(ct, set, Inside::Lower);
    EXPECT_NEAR(wrong[Measure::K1], -2.0, 1e-12);
    EXPECT_NEAR(wrong[Measure::Mean], -2.0, 1e-12);
    EXPECT_NEAR(wrong.vec(Measure::Normal)[0], -1.0, 1e-15);
    // parse
    EXPECT_EQ(parseInside("lower"), Inside::Lower);
    EXPECT_EQ(parseInside("higher"), Inside::Higher);
    EXPECT_EQ(name(Inside::Higher), "higher");
    EXPECT_THROW(parseInside("inside"), ConfigError);
}

TEST(Measure, BatchedRowsAreEvaluateBitForBit) {
    // Four samples at a time run side by side in vectors (evaluateRows, as measureTable calls
    // it); the values must be evaluate()'s exactly, lane by lane, including the lanes where
    // the gradient vanishes or the Hessian is not finite, and for sets that fall back.
    const TorusSdf torus(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.2, 0.3, 1.0).normalized(), 0.5, 0.2);
    std::vector<Sample> samples;
    for (int i = 0; i < 23; ++i) {
        const double a = 0.37 * i, b = 1.1 * i + 0.3;
        samples.push_back(exactSample(
            torus, Eigen::Vector3d((0.5 + 0.21 * std::cos(b)) * std::cos(a),
                                   (0.5 + 0.19 * std::cos(b)) * std::sin(a), 0.2 * std::sin(b))));
    }
    samples[5].gradient.setZero();                                  // |g| = 0: flagged
    samples[9].hessian(1, 2) = std::numeric_limits<double>::quiet_NaN();  // curvature undefined
    samples[10].gradient *= 1e-12;                                  // below the threshold
    samples[11].flags = kOutsideBand;                               // probe flags pass through
    for (const char* list : {"k1", "k1,k2,mean,gauss,total,flowline,curvedness,value,gradient,"
                             "gradmag,normal,hessian,geomtensor",
                             "flowline", "total,k2", "shapeindex,k1", "kv,mean", "hessian", "normal"}) {
        const MeasureSet set = MeasureSet::parse(list);
        const std::size_t columns = static_cast<std::size_t>(tableColumns(set));
        const Eigen::Vector3d view(0.3, -0.2, 1.0);
        for (Inside inside : {Inside::Lower, Inside::Higher}) {
            for (int count : {4, 3, 1}) {
                for (std::size_t first = 0; first + count <= samples.size(); first += count) {
                    std::vector<double> table(count * columns, -7.0);
                    double* rows[4];
                    for (int l = 0; l < count; ++l) rows[l] = table.data() + l * columns;
                    evaluateRows(samples.data() + first, count, set, inside, view, {}, rows);
                    for (int l = 0; l < count; ++l) {
                        const MeasureValues v = evaluate(samples[first + l], set, inside, view);
                        std::size_t c = 0;
                        for (Measure m : set.askedList()) {
                            for (int k = 0; k < componentCount(m); ++k, ++c) {
                                const double want = v.components(m)[k], got = rows[l][c];
                                EXPECT_EQ(std::memcmp(&want, &got, sizeof want), 0)
                                    << list << " sample " << first + l << " " << name(m) << "[" << k
                                    << "]: " << got << " vs " << want;
                            }
                        }
                        EXPECT_EQ(rows[l][c], static_cast<double>(v.flags)) << list << " " << first + l;
                    }
                }
            }
        }
    }
}
