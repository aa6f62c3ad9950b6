// SPDX-License-Identifier: Apache-2.0
/// @file tests/curvature/test_probe.cc
/// @brief The probe against analytic oracles: exact polynomial reproduction up to each filter
/// set's accuracy degree on rotated, sheared and anisotropic grids (footprints straddling leaves
/// and negative coordinates); convergence orders on SDFs and Marschner–Lobb; flags.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <limits>
#include <random>

#include "curvature/fields.h"
#include "curvature/kernel.h"
#include "curvature/kernel_properties.h"
#include "curvature/measure.h"
#include "curvature/probe.h"
#include "curvature/util/error.h"
#include "curvature/util/simd.h"
#include "probe_test_grids.h"

using namespace curvflow;
using namespace curvflow::curvature;
using curvflow::curvature::testgrids::mixedContentGrid;

namespace {

/// Degree below which the set reproduces value / gradient / Hessian exactly (DESIGN.md: a
/// d-derivative k-EF filter is exact for degree < d + k; the value filter runs along the other
/// axes of every derivative).
struct ExactDegrees {
    int value, gradient, hessian;
};
ExactDegrees exactDegrees(const FilterSet& fs) {
    const int kv = accuracyOrder(fs.value), k1 = accuracyOrder(fs.d1), k2 = accuracyOrder(fs.d2);
    ExactDegrees e;
    e.value = kv;
    e.gradient = std::min(kv, 1 + k1);
    e.hessian = std::min(e.gradient, 2 + k2);
    return e;
}

/// Grid maps to test: identity-like scale, anisotropic (the head CT), rotated + anisotropic,
/// sheared.
std::vector<std::pair<std::string, openvdb::math::Transform::Ptr>> testMaps() {
    std::vector<std::pair<std::string, openvdb::math::Transform::Ptr>> maps;
    maps.emplace_back("scale", makeTransform(0.1 * Eigen::Matrix3d::Identity(),
                                             Eigen::Vector3d(0.05, -0.1, 0.2)));
    maps.emplace_back("anisotropic",
                      makeTransform(Eigen::Vector3d(0.0957, 0.0957, 0.15).asDiagonal(),
                                    Eigen::Vector3d(-0.3, 0.1, 0.0)));
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    maps.emplace_back("rotated", makeTransform(R * Eigen::Vector3d(0.08, 0.1, 0.13).asDiagonal(),
                                               Eigen::Vector3d(0.2, 0.3, -0.1)));
    Eigen::Matrix3d shear;
    shear << 0.1, 0.03, -0.02, 0.0, 0.09, 0.04, 0.01, 0.0, 0.12;
    maps.emplace_back("sheared", makeTransform(shear, Eigen::Vector3d(0.0, -0.2, 0.1)));
    return maps;
}

/// Every named set plus custom triples of the parameterised families (Mitchell–Netravali BC).
std::vector<std::string> testedSets() {
    std::vector<std::string> sets = namedFilterSets();
    sets.push_back("bc:1/3,1/3/bc:1/3,1/3:d1/bc:1/3,1/3:d2");
    sets.push_back("bc:1,0/bc:1,0:d1/bc:1,0:d2");  // = the cubic B-spline
    return sets;
}

double relErr(double got, double want, double scale) {
    return std::abs(got - want) / std::max(1.0, scale);
}

}  // namespace

TEST(Probe, ReproducesPolynomialsToTheAccuracyDegreeOnAnyAffineGrid) {
    // index box [-12, 19]^3: footprints cross leaf boundaries and the origin
    const openvdb::CoordBBox box(openvdb::Coord(-12), openvdb::Coord(19));
    for (const std::string& setName : testedSets()) {
        const FilterSet fs = FilterSet::fromSpec(setName);
        const ExactDegrees ex = exactDegrees(fs);
        SCOPED_TRACE(setName + " exact below degree value " + std::to_string(ex.value) +
                     " gradient " + std::to_string(ex.gradient) + " hessian " +
                     std::to_string(ex.hessian));
        EXPECT_GE(ex.value, 1) << "every set reproduces constants";
        for (const auto& map : testMaps()) {
            const std::string& mapName = map.first;
            const openvdb::math::Transform::Ptr& xform = map.second;  // (a lambda captures it)
            for (int degree = 0; degree <= std::min(ex.value - 1, Polynomial::kMaxDegree); ++degree) {
                SCOPED_TRACE(mapName + " degree " + std::to_string(degree));
                const Polynomial poly = Polynomial::random(degree, 17u + degree);
                const openvdb::FloatGrid::Ptr grid = sampleField(poly, *xform, box);
                // float storage: compare at a tolerance above float rounding of the samples
                Probe probe(*grid, fs);
                probe.visit([&](auto& p) {
                    std::mt19937 rng(5);
                    std::uniform_real_distribution<double> u(-7.0, 14.0);
                    double worstV = 0, worstG = 0, worstH = 0;
                    for (int i = 0; i < 40; ++i) {
                        const Eigen::Vector3d xi(u(rng), u(rng), u(rng));
                        const openvdb::Vec3d w = xform->indexToWorld(openvdb::Vec3d(xi[0], xi[1], xi[2]));
                        const Eigen::Vector3d xw(w[0], w[1], w[2]);
                        const FieldSample exact = poly.eval(xw);
                        const Sample s = p.atWorld(xw, Need::Hessian);
                        EXPECT_EQ(s.flags & kOutsideBand, 0u);
                        worstV = std::max(worstV, relErr(s.value, exact.value, std::abs(exact.value)));
                        if (degree < ex.gradient) {
                            worstG = std::max(worstG, (s.gradient - exact.gradient).norm() /
                                                          std::max(1.0, exact.gradient.norm()));
                        }
                        if (degree < ex.hessian) {
                            worstH = std::max(worstH, (s.hessian - exact.hessian).norm() /
                                                          std::max(1.0, exact.hessian.norm()));
                        }
                    }
                    // samples are floats (relative 6e-8 of the values, which reach ~1e2 here);
                    // derivatives divide by the spacing once or twice
                    EXPECT_LT(worstV, 2e-5);
                    EXPECT_LT(worstG, 2e-4);
                    EXPECT_LT(worstH, 5e-3);
                });
            }
        }
    }
}

TEST(Probe, PolynomialReproductionIsExactInDoublePrecisionArithmetic) {
    // Integer-valued samples are stored exactly in float: then reproduction must hold to
    // rounding of the double arithmetic. x^2 - 3xy + 2z on an integer lattice.
    Polynomial poly;
    poly.coef(2, 0, 0) = 1.0;
    poly.coef(1, 1, 0) = -3.0;
    poly.coef(0, 0, 1) = 2.0;
    const openvdb::math::Transform::Ptr xform =
        makeTransform(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
    const openvdb::FloatGrid::Ptr grid =
        sampleField(poly, *xform, openvdb::CoordBBox(openvdb::Coord(-10), openvdb::Coord(10)));
    for (const std::string& setName : testedSets()) {
        const FilterSet fs = FilterSet::fromSpec(setName);
        const ExactDegrees ex = exactDegrees(fs);
        Probe probe(*grid, fs);
        probe.visit([&](auto& p) {
            for (const Eigen::Vector3d& x : {Eigen::Vector3d(0.3, -0.7, 1.25),
                                            Eigen::Vector3d(-3.5, 2.0, 0.01)}) {
                const FieldSample e = poly.eval(x);
                const Sample s = p.atWorld(x, Need::Hessian);
                if (ex.value > 2) {
                    EXPECT_NEAR(s.value, e.value, 1e-11) << setName;
                }
                if (ex.gradient > 2) {
                    EXPECT_LT((s.gradient - e.gradient).norm(), 1e-11) << setName;
                }
                if (ex.hessian > 2) {
                    EXPECT_LT((s.hessian - e.hessian).norm(), 1e-11) << setName;
                }
            }
        });
    }
}

TEST(Probe, IndexAndWorldAgreeAndCachedCellsRefetchNothing) {
    const SphereSdf sphere(Eigen::Vector3d::Zero(), 0.5);
    const openvdb::FloatGrid::Ptr grid = sampleFieldOnBox(sphere, 41, Eigen::Vector3d::Constant(-1),
                                                          Eigen::Vector3d::Constant(1));
    ProbeT<4> p(*grid, FilterSet::fromSpec("bspline3"));
    const Eigen::Vector3d xw(0.31, -0.22, 0.17);
    const Sample a = p.atWorld(xw, Need::Hessian);
    const Sample b = p.atIndex(p.indexFromWorld(xw), Need::Hessian);
    EXPECT_EQ(a.value, b.value);
    EXPECT_EQ(a.gradient, b.gradient);
    EXPECT_EQ(a.hessian, b.hessian);
    EXPECT_EQ(p.fetchCount(), 1u);
    p.atWorld(xw + Eigen::Vector3d(0.001, 0.001, 0.001), Need::Value);  // same cell
    EXPECT_EQ(p.fetchCount(), 1u);
    // lower needs give the same value
    EXPECT_EQ(p.atWorld(xw, Need::Value).value, a.value);
    EXPECT_EQ(p.atWorld(xw, Need::Gradient).gradient, a.gradient);
}

// cellValueBounds: the value at any point of a cell lies in the bound, for every named set
// (negative lobes included); non-negative kernels give the footprint's range itself.
TEST(Probe, CellValueBoundsHoldEverywhereInTheCell) {
    const MarschnerLobb ml;
    const openvdb::FloatGrid::Ptr grid = sampleFieldOnBox(ml, 25, Eigen::Vector3d::Constant(-1),
                                                          Eigen::Vector3d::Constant(1));
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> cellPick(5.0, 19.0), frac(0.0, 1.0);
    for (const std::string& set : namedFilterSets()) {
        SCOPED_TRACE(set);
        Probe probe(*grid, FilterSet::fromSpec(set));
        probe.visit([&](auto& p) {
            ASSERT_GT(p.valueAbsWeightSum(), 0.0);  // every named value kernel is a partition of unity
            if (set == "bspline3" || set == "bspline5") {
                EXPECT_LT(p.valueAbsWeightSum(), 1.01);  // non-negative: L = 1 (+ the margin)
            } else if (set == "catmull-rom") {
                EXPECT_GT(p.valueAbsWeightSum(), 1.05);  // negative lobes widen the bound
            }
            for (int c = 0; c < 40; ++c) {
                const Eigen::Vector3d cell(std::floor(cellPick(rng)), std::floor(cellPick(rng)),
                                           std::floor(cellPick(rng)));
                double lo = 0, hi = 0;
                std::uint32_t flags = 0;
                ASSERT_TRUE(p.cellValueBounds(cell + Eigen::Vector3d::Constant(0.5), lo, hi, flags));
                EXPECT_EQ(flags, 0u);
                double vmin = 1e300, vmax = -1e300;
                for (int k = 0; k < 60; ++k) {  // the cell's corners and random points in it
                    const Eigen::Vector3d f =
                        k < 8 ? Eigen::Vector3d(k & 1, (k >> 1) & 1, (k >> 2) & 1) * (1 - 1e-12)
                              : Eigen::Vector3d(frac(rng), frac(rng), frac(rng));
                    const double v = p.atIndex(cell + f, Need::Value).value;
                    vmin = std::min(vmin, v);
                    vmax = std::max(vmax, v);
                }
                EXPECT_LE(lo, vmin);
                EXPECT_GE(hi, vmax);
            }
        });
    }
    // A NaN in the footprint: no bound.
    grid->tree().setValue(openvdb::Coord(12, 12, 12), std::nanf(""));
    ProbeT<4> p(*grid, FilterSet::fromSpec("bspline3"));
    double lo, hi;
    std::uint32_t flags;
    EXPECT_FALSE(p.cellValueBounds(Eigen::Vector3d(12.5, 12.5, 12.5), lo, hi, flags));
}

namespace {

/// RMS errors of measures over points on (or near) the zero set of an SDF.
struct Errors {
    double value = 0, gradient = 0, k1 = 0, k2 = 0, mean = 0, gauss = 0;
    int n = 0;
    void finish() {
        for (double* e : {&value, &gradient, &k1, &k2, &mean, &gauss}) *e = std::sqrt(*e / n);
    }
};

template <class ExactK>
Errors sdfErrors(const Field& field, const std::vector<Eigen::Vector3d>& points, int n,
                 const FilterSet& fs, ExactK exactK) {
    SampleOptions opt;
    opt.bandWidth = 8.0 * 2.0 / (n - 1);  // 8 voxels: wider than any footprint
    const openvdb::FloatGrid::Ptr grid = sampleFieldOnBox(
        field, n, Eigen::Vector3d::Constant(-1), Eigen::Vector3d::Constant(1), opt);
    MeasureSet set = MeasureSet::parse("value,gradient,k1,k2,mean,gauss");
    Errors e;
    Probe probe(*grid, fs);
    probe.visit([&](auto& p) {
        for (const Eigen::Vector3d& x : points) {
            const Sample s = p.atWorld(x, set.maxNeed());
            EXPECT_EQ(s.flags, 0u);
            const MeasureValues m = evaluate(s, set, Inside::Lower);
            const FieldSample f = field.eval(x);
            double k1, k2;
            exactK(x, k1, k2);
            e.value += std::pow(m[Measure::Value] - f.value, 2);
            e.gradient += (m.vec(Measure::Gradient) - f.gradient).squaredNorm();
            e.k1 += std::pow(m[Measure::K1] - k1, 2);
            e.k2 += std::pow(m[Measure::K2] - k2, 2);
            e.mean += std::pow(m[Measure::Mean] - 0.5 * (k1 + k2), 2);
            e.gauss += std::pow(m[Measure::Gauss] - k1 * k2, 2);
            ++e.n;
        }
    });
    e.finish();
    return e;
}

/// Random points within +-0.5 voxel (of the coarsest grid) of the zero set of a field.
std::vector<Eigen::Vector3d> pointsNearSurface(const Field& f, int count, double halo,
                                               unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-0.9, 0.9), t(-halo, halo);
    std::vector<Eigen::Vector3d> pts;
    while (static_cast<int>(pts.size()) < count) {
        Eigen::Vector3d x(u(rng), u(rng), u(rng));
        // Newton steps onto the zero set (SDF: one is exact), then offset along the normal
        for (int it = 0; it < 5; ++it) {
            const FieldSample s = f.eval(x);
            if (s.gradient.norm() < 1e-6) break;
            x -= s.value * s.gradient / s.gradient.squaredNorm();
        }
        const FieldSample s = f.eval(x);
        if (std::abs(s.value) > 1e-9 || x.cwiseAbs().maxCoeff() > 0.8) continue;
        pts.push_back(x + t(rng) * s.gradient.normalized());
    }
    return pts;
}

}  // namespace

TEST(Probe, CurvatureOfSdfsConvergesAtThePromisedOrder) {
    const SphereSdf sphere(Eigen::Vector3d(0.03, -0.02, 0.01), 0.55);
    const CylinderSdf cylinder(Eigen::Vector3d(0.01, 0.02, 0.0), Eigen::Vector3d(1, 1, 2), 0.4);
    const TorusSdf torus(Eigen::Vector3d(0.01, 0.0, -0.02), Eigen::Vector3d(0.2, 0.3, 1.0), 0.5, 0.25);
    struct Case {
        const Field* field;
        std::function<void(const Eigen::Vector3d&, double&, double&)> k;
    };
    const std::vector<Case> cases = {
        {&sphere, [&](const Eigen::Vector3d& x, double& k1, double& k2) {
             k1 = k2 = 1.0 / (x - Eigen::Vector3d(0.03, -0.02, 0.01)).norm();
         }},
        {&cylinder, [&](const Eigen::Vector3d& x, double& k1, double& k2) {
             k1 = 1.0 / (cylinder.eval(x).value + 0.4);
             k2 = 0.0;
         }},
        {&torus, [&](const Eigen::Vector3d& x, double& k1, double& k2) { torus.curvatures(x, k1, k2); }},
    };
    for (const std::string& setName : testedSets()) {
        const FilterSet fs = FilterSet::fromSpec(setName);
        const int order = std::min({accuracyOrder(fs.value), accuracyOrder(fs.d1),
                                    accuracyOrder(fs.d2)});
        for (const Case& c : cases) {
            const std::vector<Eigen::Vector3d> pts = pointsNearSurface(*c.field, 150, 0.02, 3);
            const Errors e1 = sdfErrors(*c.field, pts, 41, fs, c.k);
            const Errors e2 = sdfErrors(*c.field, pts, 81, fs, c.k);
            const double obs = std::log2(e1.mean / e2.mean);
            const double obsK1 = std::log2(e1.k1 / e2.k1);
            std::printf("%-14s %-9s order %d  mean RMS %.3g -> %.3g (observed %.2f), k1 %.3g -> "
                        "%.3g (%.2f), gauss %.3g, value %.2g, gradient %.2g\n",
                        setName.c_str(), c.field->name().c_str(), order, e1.mean, e2.mean, obs,
                        e1.k1, e2.k1, obsK1, e2.gauss, e2.value, e2.gradient);
            SCOPED_TRACE(setName + " on " + c.field->name());
            // observed order at least the promised one (0.25 of slack for pre-asymptotics)
            EXPECT_GE(obs, order - 0.25);
            EXPECT_GE(obsK1, order - 0.25);
            EXPECT_LT(e2.mean, 0.05 * 1.0 / 0.25);  // well resolved at 81^3
        }
    }
}

TEST(Probe, MarschnerLobbConvergesAtThePromisedOrder) {
    // 41^3 aliases the fM = 6 ripples (the point of the test volume); from 81^3 on the error
    // falls at the kernels' order. Points on the 0.5 isosurface where total curvature <= 10.
    const MarschnerLobb ml;
    struct Shifted : Field {
        const MarschnerLobb& f;
        explicit Shifted(const MarschnerLobb& ml) : f(ml) {}
        FieldSample eval(const Eigen::Vector3d& x) const override {
            FieldSample s = f.eval(x);
            s.value -= 0.5;
            return s;
        }
        std::string name() const override { return "ml-0.5"; }
    } shifted(ml);
    std::vector<Eigen::Vector3d> pts;
    const MeasureSet set = MeasureSet::parse("gradient,mean,total");
    for (const Eigen::Vector3d& x : pointsNearSurface(shifted, 400, 0.0, 11)) {
        const FieldSample s = ml.eval(x);
        Sample exact;
        exact.gradient = s.gradient;
        exact.hessian = s.hessian;
        const MeasureValues m = evaluate(exact, set, Inside::Higher);
        if (m[Measure::Total] <= 10.0 && std::abs(x[2]) < 0.8) pts.push_back(x);
        if (pts.size() == 120) break;
    }
    ASSERT_GE(pts.size(), 60u);
    for (const std::string& setName : testedSets()) {
        const FilterSet fs = FilterSet::fromSpec(setName);
        const int order = std::min({accuracyOrder(fs.value), accuracyOrder(fs.d1),
                                    accuracyOrder(fs.d2)});
        double err[2] = {0, 0}, errG[2] = {0, 0};
        const int ns[2] = {81, 161};
        for (int r = 0; r < 2; ++r) {
            const openvdb::FloatGrid::Ptr grid = sampleFieldOnBox(
                ml, ns[r], Eigen::Vector3d::Constant(-1), Eigen::Vector3d::Constant(1));
            Probe probe(*grid, fs);
            probe.visit([&](auto& p) {
                for (const Eigen::Vector3d& x : pts) {
                    const MeasureValues m = evaluate(p.atWorld(x, Need::Hessian), set, Inside::Higher);
                    const FieldSample s = ml.eval(x);
                    Sample exact;
                    exact.gradient = s.gradient;
                    exact.hessian = s.hessian;
                    const MeasureValues me = evaluate(exact, set, Inside::Higher);
                    err[r] += std::pow(m[Measure::Mean] - me[Measure::Mean], 2);
                    errG[r] += (m.vec(Measure::Gradient) - me.vec(Measure::Gradient)).squaredNorm();
                }
            });
            err[r] = std::sqrt(err[r] / pts.size());
            errG[r] = std::sqrt(errG[r] / pts.size());
        }
        const double obs = std::log2(err[0] / err[1]);
        std::printf("%-14s marschner-lobb order %d  mean RMS %.3g (81^3) -> %.3g (161^3), observed "
                    "%.2f; gradient %.3g -> %.3g\n",
                    setName.c_str(), order, err[0], err[1], obs, errG[0], errG[1]);
        EXPECT_GE(obs, order - 0.35) << setName;
    }
}

TEST(Probe, FlagsAtTheBandEdgeAndAtZeroGradient) {
    const SphereSdf sphere(Eigen::Vector3d::Zero(), 0.5);
    SampleOptions opt;
    opt.bandWidth = 3 * 0.05;  // 3 voxels
    const openvdb::FloatGrid::Ptr band = sampleFieldOnBox(
        sphere, 41, Eigen::Vector3d::Constant(-1), Eigen::Vector3d::Constant(1), opt);
    EXPECT_TRUE(band->getGridClass() == openvdb::GRID_LEVEL_SET);
    ProbeT<4> p(*band, FilterSet::fromSpec("bspline3"));
    // on the surface: whole footprint (radius 2 voxels) inside the band
    EXPECT_EQ(p.atWorld(Eigen::Vector3d(0.5, 0.0, 0.0), Need::Hessian).flags, 0u);
    // 2 voxels out: the footprint reaches 4 voxels out, beyond the 3-voxel band
    const Sample edge = p.atWorld(Eigen::Vector3d(0.6, 0.0, 0.0), Need::Hessian);
    EXPECT_NE(edge.flags & kOutsideBand, 0u);
    EXPECT_TRUE(std::isfinite(edge.value) && edge.gradient.allFinite() && edge.hessian.allFinite());
    // deep inside: background tiles (signed flood fill), flagged, finite
    const Sample deep = p.atWorld(Eigen::Vector3d(0.0, 0.05, 0.0), Need::Hessian);
    EXPECT_NE(deep.flags & kOutsideBand, 0u);
    EXPECT_LT(deep.value, 0.0);
    // far outside any grid: flagged, finite
    const Sample far = p.atWorld(Eigen::Vector3d(1e12, 0, 0), Need::Hessian);
    EXPECT_NE(far.flags & kOutsideBand, 0u);

    // a constant field: |g| = 0 -> kSmallGradient, curvature 0, never NaN
    Polynomial constant;
    constant.coef(0, 0, 0) = 2.0;
    const openvdb::FloatGrid::Ptr flat = sampleFieldOnBox(constant, 16, Eigen::Vector3d::Zero(),
                                                          Eigen::Vector3d::Ones());
    ProbeT<4> q(*flat, FilterSet::fromSpec("bspline3"));
    const Sample s = q.atWorld(Eigen::Vector3d::Constant(0.5), Need::Hessian);
    EXPECT_NE(s.flags & kSmallGradient, 0u);
    const MeasureValues m = evaluate(s, MeasureSet::parse("k1,k2,mean,gauss,flowline,normal,kv,dir1"),
                                     Inside::Lower);
    EXPECT_NE(m.flags & kSmallGradient, 0u);
    for (double v : m.v) EXPECT_TRUE(std::isfinite(v));
    EXPECT_EQ(m[Measure::K1], 0.0);
    EXPECT_EQ(m.vec(Measure::Normal), Eigen::Vector3d::Zero());
}

TEST(Probe, RejectsUnusableSetups) {
    const SphereSdf sphere(Eigen::Vector3d::Zero(), 0.5);
    const openvdb::FloatGrid::Ptr grid = sampleFieldOnBox(sphere, 9, Eigen::Vector3d::Constant(-1),
                                                          Eigen::Vector3d::Constant(1));
    EXPECT_THROW(ProbeT<2>(*grid, FilterSet::fromSpec("bspline3")), ConfigError);
    openvdb::FloatGrid::Ptr persp = grid->deepCopy();
    persp->setTransform(openvdb::math::Transform::createFrustumTransform(
        openvdb::BBoxd(openvdb::Vec3d(0), openvdb::Vec3d(8)), 0.5, 1.0, 1.0));
    EXPECT_THROW(Probe(*persp, FilterSet::fromSpec("bspline3")), ConfigError);
}

namespace {

/// The textbook convolution the probe must equal: sum over the footprint of
/// w(x) w(y) w(z) f(ijk) with one accessor lookup per voxel, in index space.
struct NaiveSample {
    double d[10];  // f, fx, fy, fz, fxx, fxy, fxz, fyy, fyz, fzz
    bool allActive;
};
NaiveSample naiveProbe(const openvdb::FloatGrid& grid, const FilterSet& fs,
                       const Eigen::Vector3d& x) {
    const int S = fs.support();
    const Kernel1D* k[3] = {&fs.value, &fs.d1, &fs.d2};
    std::vector<double> w[3][3];  // [order][axis]
    int i0[3];
    for (int a = 0; a < 3; ++a) {
        i0[a] = static_cast<int>(std::floor(x[a]));
        for (int o = 0; o < 3; ++o) {
            w[o][a].resize(S);
            k[o]->weightsPadded(S, x[a] - i0[a], w[o][a].data());
        }
    }
    const int orders[10][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {2, 0, 0},
                               {1, 1, 0}, {1, 0, 1}, {0, 2, 0}, {0, 1, 1}, {0, 0, 2}};
    NaiveSample out{};
    out.allActive = true;
    openvdb::FloatGrid::ConstAccessor acc = grid.getConstAccessor();
    for (int a = 0; a < S; ++a) {
        for (int b = 0; b < S; ++b) {
            for (int c = 0; c < S; ++c) {
                const openvdb::Coord ijk(i0[0] - S / 2 + 1 + a, i0[1] - S / 2 + 1 + b,
                                         i0[2] - S / 2 + 1 + c);
                const double f = acc.getValue(ijk);
                out.allActive &= acc.isValueOn(ijk);
                for (int m = 0; m < 10; ++m) {
                    out.d[m] += w[orders[m][0]][0][a] * w[orders[m][1]][1][b] *
                                w[orders[m][2]][2][c] * f;
                }
            }
        }
    }
    return out;
}

}  // namespace

/// The fetch (leaf rows split at leaf boundaries, tiles and background read like leaves, the
/// active mask read byte-wise) and the contraction, in both instantiations, against the
/// textbook sum, for every support: value, gradient, Hessian and the band flag, at random
/// points of mixed content.
TEST(Probe, MatchesANaiveConvolutionOverLeavesTilesAndBackground) {
    const openvdb::FloatGrid::Ptr grid = mixedContentGrid();
    const Eigen::Matrix3d J =
        Eigen::Vector3d(1 / 0.1, 1 / 0.12, 1 / 0.15).asDiagonal();  // d(index)/d(world)
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-10.0, 18.0);
    const LeafTable table(*grid);
    ASSERT_FALSE(table.empty());
    for (const char* spec : {"bspline3", "catmull-rom", "c4hexic", "moller8"}) {
        SCOPED_TRACE(spec);
        const FilterSet fs = FilterSet::fromSpec(spec);
        for (int mode = 0; mode < 4; ++mode) {
            // the plain / AVX2 instantiation of the kernels, leaves found by the tree / the
            // leaf table
            const simd::Isa isa = mode & 1 ? simd::Isa::Avx2 : simd::Isa::Scalar;
            const bool withTable = mode & 2;
            if (isa == simd::Isa::Avx2 && simd::cpuBest() != simd::Isa::Avx2) continue;
            SCOPED_TRACE(testing::Message() << simd::name(isa) << " table " << withTable);
            const simd::ScopedIsa scoped(isa);
            Probe probe(*grid, fs);
            EXPECT_EQ(probe.visit([](auto& p) { return p.isa(); }), isa);
            probe.setLeafTable(withTable ? &table : nullptr);
            Probe plain(*grid, fs);  // no table
            int mixed = 0;
            // the fetches the probe must make (one per new cell), and those whose footprint
            // meets only leaves (no tile, no background): the ones the table serves
            std::uint64_t fetches = 0, tableServed = 0;
            openvdb::Coord lastLo(std::numeric_limits<int>::max());
            for (int i = 0; i < 600; ++i) {
                const Eigen::Vector3d xi(u(rng), u(rng), 0.5 * u(rng) - 4.0);
                const int S = fs.support();
                const openvdb::Coord lo(int(std::floor(xi[0])) - S / 2 + 1,
                                        int(std::floor(xi[1])) - S / 2 + 1,
                                        int(std::floor(xi[2])) - S / 2 + 1);
                if (lo != lastLo) {
                    ++fetches;
                    bool leaves = true;
                    for (int o = 0; o < 8; ++o) {
                        const openvdb::Coord d(o & 1, (o >> 1) & 1, (o >> 2) & 1);
                        bool reached = true;
                        for (int a = 0; a < 3; ++a) reached &= d[a] == 0 || (lo[a] & 7) + S > 8;
                        const openvdb::Coord leaf =
                            (lo & ~7).offsetBy(8 * d[0], 8 * d[1], 8 * d[2]);
                        if (reached) leaves &= grid->tree().probeConstLeaf(leaf) != nullptr;
                    }
                    tableServed += leaves;
                    lastLo = lo;
                }
                const NaiveSample ref = naiveProbe(*grid, fs, xi);
                const Sample s = probe.visit([&](auto& p) { return p.atIndex(xi, Need::Hessian); });
                if (withTable) {  // the table changes how leaves are found, not one bit
                    const Sample t = plain.visit([&](auto& p) { return p.atIndex(xi, Need::Hessian); });
                    EXPECT_EQ(s.value, t.value);
                    EXPECT_EQ(s.gradient, t.gradient);
                    EXPECT_EQ(s.hessian, t.hessian);
                    EXPECT_EQ(s.flags, t.flags);
                }
                const Sample v = probe.visit([&](auto& p) { return p.atIndex(xi, Need::Value); });
                const Sample g = probe.visit([&](auto& p) { return p.atIndex(xi, Need::Gradient); });
                const double tol = 1e-12 * 64;  // |f| <= 2, weights O(1): round-off only
                EXPECT_NEAR(s.value, ref.d[0], tol);
                EXPECT_NEAR(v.value, ref.d[0], tol);
                EXPECT_NEAR(g.value, ref.d[0], tol);
                for (int a = 0; a < 3; ++a) {
                    EXPECT_NEAR(s.gradient[a], J(a, a) * ref.d[1 + a], tol * 10);
                    EXPECT_NEAR(g.gradient[a], J(a, a) * ref.d[1 + a], tol * 10);
                }
                const double H[3][3] = {{ref.d[4], ref.d[5], ref.d[6]},
                                        {ref.d[5], ref.d[7], ref.d[8]},
                                        {ref.d[6], ref.d[8], ref.d[9]}};
                for (int a = 0; a < 3; ++a) {
                    for (int b = 0; b < 3; ++b) {
                        EXPECT_NEAR(s.hessian(a, b), J(a, a) * J(b, b) * H[a][b], tol * 100);
                    }
                }
                EXPECT_EQ((s.flags & kOutsideBand) != 0, !ref.allActive) << xi.transpose();
                mixed += !ref.allActive;
            }
            // the points reached tiles, background and inactive voxels, and active content
            EXPECT_GT(mixed, 30);
            EXPECT_LT(mixed, 600 - 30);
            // with the table, exactly the footprints that meet only leaves took the table path
            // (the rest walked the tree); without it, none did
            const std::uint64_t tableFetches =
                probe.visit([](auto& p) { return p.tableFetchCount(); });
            EXPECT_EQ(probe.visit([](auto& p) { return p.fetchCount(); }), fetches);
            if (withTable) {
                EXPECT_EQ(tableFetches, tableServed);
                EXPECT_GT(tableFetches, 90u);
                EXPECT_LT(tableFetches, probe.visit([](auto& p) { return p.fetchCount(); }));
            } else {
                EXPECT_EQ(tableFetches, 0u);
            }
        }
    }
}

/// The leaf table holds every leaf's buffer and mask at its cell and nothing elsewhere; it is
/// not built for a sparse box; a probe refuses a table of another grid.
TEST(Probe, LeafTableHoldsTheLeavesOfItsGrid) {
    const openvdb::FloatGrid::Ptr grid = mixedContentGrid();
    const LeafTable table(*grid);
    ASSERT_FALSE(table.empty());
    std::size_t leaves = 0, dense = 0;
    for (auto it = grid->tree().cbeginLeaf(); it; ++it) {
        const LeafTable::Entry* e = table.find(it->origin());
        ASSERT_NE(e, nullptr);
        EXPECT_EQ(e->data, it->buffer().data());
        if (it->getValueMask().isOn()) {
            EXPECT_EQ(e->activeBytes, nullptr);
            ++dense;
        } else {
            ASSERT_NE(e->activeBytes, nullptr);
            for (int x = 0; x < 8; ++x) {
                for (int y = 0; y < 8; ++y) {
                    for (int z = 0; z < 8; ++z) {
                        EXPECT_EQ(((e->activeBytes[8 * x + y] >> z) & 1) != 0,
                                  it->isValueOn(openvdb::Coord(x, y, z) + it->origin()));
                    }
                }
            }
        }
        ++leaves;
    }
    EXPECT_GT(dense, 0u);
    EXPECT_LT(dense, leaves);
    // cells without a leaf (tiles, background) have no data; cells outside the box no entry
    const openvdb::CoordBBox box = grid->evalActiveVoxelBoundingBox();
    std::size_t empty = 0;
    for (int x = box.min()[0] & ~7; x <= box.max()[0]; x += 8) {
        for (int y = box.min()[1] & ~7; y <= box.max()[1]; y += 8) {
            for (int z = box.min()[2] & ~7; z <= box.max()[2]; z += 8) {
                const openvdb::Coord o(x, y, z);
                const LeafTable::Entry* e = table.find(o);
                if (grid->tree().probeConstLeaf(o) == nullptr && e != nullptr) {
                    EXPECT_EQ(e->data, nullptr) << o;
                    ++empty;
                }
            }
        }
    }
    EXPECT_GT(empty, 0u);
    EXPECT_EQ(table.find(openvdb::Coord(1 << 20)), nullptr);
    // the strides step one leaf along x and y (z: 1), and the cells one leaf past the last
    // leaves are entries without data
    for (auto it = grid->tree().cbeginLeaf(); it; ++it) {
        const openvdb::Coord o = it->origin();
        const LeafTable::Entry* e = table.find(o);
        EXPECT_EQ(e + table.strideX(), table.find(o.offsetBy(8, 0, 0)));
        EXPECT_EQ(e + table.strideY(), table.find(o.offsetBy(0, 8, 0)));
        EXPECT_EQ(e + 1, table.find(o.offsetBy(0, 0, 8)));
        EXPECT_NE(e->maskBytes, nullptr);
        EXPECT_EQ(e->maskBytes[8 * 3 + 5], e->activeBytes ? e->activeBytes[8 * 3 + 5] : 0xFF);
        // the neighbour bits: offset (dx | dy << 1 | dz << 2) holds a leaf / a dense leaf
        for (unsigned b = 0; b < 8; ++b) {
            const openvdb::Coord n = o.offsetBy(8 * (b & 1), 8 * ((b >> 1) & 1), 8 * ((b >> 2) & 1));
            const auto* leaf = grid->tree().probeConstLeaf(n);
            EXPECT_EQ(((e->present >> b) & 1) != 0, leaf != nullptr) << o << " offset " << b;
            EXPECT_EQ(((e->dense >> b) & 1) != 0, leaf && leaf->getValueMask().isOn())
                << o << " offset " << b;
        }
    }
    const openvdb::Coord past = (box.max() & ~7).offsetBy(8, 8, 8);
    ASSERT_NE(table.find(past), nullptr);
    EXPECT_EQ(table.find(past)->data, nullptr);
    EXPECT_EQ(table.find(past.offsetBy(8, 0, 0)), nullptr);

    // two leaves 8000 voxels apart: a box of 10^3 x 1 x 1 cells for 2 leaves is too sparse
    openvdb::FloatGrid sparse(0.f);
    sparse.tree().setValue(openvdb::Coord(0), 1.f);
    sparse.tree().setValue(openvdb::Coord(8000, 0, 0), 1.f);
    EXPECT_TRUE(LeafTable(sparse).empty());

    Probe probe(*grid, FilterSet::fromSpec("bspline3"));
    const LeafTable other(sparse);
    EXPECT_THROW(probe.setLeafTable(&other), ConfigError);
}
