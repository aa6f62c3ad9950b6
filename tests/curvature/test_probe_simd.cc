// SPDX-License-Identifier: Apache-2.0
/// @file tests/curvature/test_probe_simd.cc
/// @brief The plain and the AVX2 instantiations of the probe's kernels (fetch, weights,
/// contraction, the four-point locate) and of the batched curvature measures give the same
/// bits: for every support (2, 4, 6, 8), value, gradient and Hessian, leaves found through the
/// tree and through the leaf table, atIndex, atWorld, atWorld4, cellValueBounds and
/// measureTable. Each comparison builds one side under simd::ScopedIsa(Scalar) and the other
/// under simd::ScopedIsa(Avx2) (the default on an AVX2 host).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "curvature/fields.h"
#include "curvature/kernel.h"
#include "curvature/measure.h"
#include "curvature/probe.h"
#include "curvature/probe_batch.h"
#include "curvature/util/simd.h"
#include "probe_test_grids.h"

using namespace curvflow;
using namespace curvflow::curvature;

#define CURVFLOW_SKIP_WITHOUT_AVX2()        \
    if (simd::cpuBest() != simd::Isa::Avx2) \
    GTEST_SKIP() << "this CPU has no AVX2 + FMA: only the plain instantiation runs"

namespace {

bool sameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

/// Components of two samples whose bits differ (value, gradient, Hessian, flags).
int bitDifferences(const Sample& a, const Sample& b) {
    int n = !sameBits(a.value, b.value) + (a.flags != b.flags);
    for (int i = 0; i < 3; ++i) n += !sameBits(a.gradient[i], b.gradient[i]);
    for (int i = 0; i < 9; ++i) n += !sameBits(a.hessian(i), b.hessian(i));
    return n;
}

/// One filter set of each support the probe has: 2, 4, 6 and 8. (No second-derivative
/// filter of support 2 is continuous; for support 2 the d2 kernel is an arbitrary table of
/// that support, enough for a comparison of the arithmetic.)
const char* const kSetsOfEverySupport[] = {"tent/tent:d1/poly:2,1,2:1 -2 -1 2", "bspline3",
                                           "c4hexic", "moller8"};

/// Marschner-Lobb on a rotated, anisotropic grid: the general chain rule, dense leaves.
openvdb::FloatGrid::Ptr rotatedMarschnerLobb() {
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, -1, 2).normalized()).toRotationMatrix();
    return sampleField(
        MarschnerLobb(),
        *makeTransform(R * Eigen::Vector3d(0.05, 0.05, 0.07).asDiagonal(), Eigen::Vector3d::Zero()),
        openvdb::CoordBBox(openvdb::Coord(-24), openvdb::Coord(24)));
}

struct GridCase {
    const char* name;
    openvdb::FloatGrid::Ptr grid;
    bool axisAligned;  // J diagonal
};
std::vector<GridCase> gridCases() {
    return {{"mixed content", testgrids::mixedContentGrid(), true},
            {"rotated marschner-lobb", rotatedMarschnerLobb(), false}};
}

/// World points over the grid's active box and a little beyond: random ones, ones on
/// lattice planes (t = 0 on an axis) and leaf boundaries, and points that are far or not
/// finite.
std::vector<Eigen::Vector3d> testPoints(const openvdb::FloatGrid& grid, int n, unsigned seed) {
    const openvdb::CoordBBox box = grid.evalActiveVoxelBoundingBox();
    std::mt19937 rng(seed);
    std::vector<Eigen::Vector3d> pts;
    for (int i = 0; i < n; ++i) {
        openvdb::Vec3d xi;
        for (int a = 0; a < 3; ++a) {
            std::uniform_real_distribution<double> u(box.min()[a] - 3.0, box.max()[a] + 3.0);
            xi[a] = u(rng);
        }
        if (i % 7 == 1) xi[i % 3] = std::floor(xi[i % 3] / 8.0) * 8.0;   // a leaf boundary
        if (i % 11 == 2) xi[(i + 1) % 3] = std::floor(xi[(i + 1) % 3]);  // a lattice plane
        const openvdb::Vec3d w = grid.indexToWorld(xi);
        pts.emplace_back(w[0], w[1], w[2]);
    }
    pts.emplace_back(1e12, 0.0, 0.0);
    pts.emplace_back(std::numeric_limits<double>::quiet_NaN(), 0.0, 0.0);
    pts.emplace_back(0.0, -1e300, 0.0);
    return pts;
}

/// Run f with a probe of each instantiation, built under the ScopedIsa that names it.
template <class F>
void withBothProbes(const openvdb::FloatGrid& grid, const FilterSet& fs, const LeafTable* table,
                    F f) {
    auto make = [&](simd::Isa isa) {
        const simd::ScopedIsa scoped(isa);
        Probe p(grid, fs);
        p.setLeafTable(table);
        return p;
    };
    Probe plain = make(simd::Isa::Scalar), avx2 = make(simd::Isa::Avx2);
    EXPECT_EQ(plain.visit([](auto& p) { return p.isa(); }), simd::Isa::Scalar);
    EXPECT_EQ(avx2.visit([](auto& p) { return p.isa(); }), simd::Isa::Avx2);
    f(plain, avx2);
}

}  // namespace

TEST(ProbeSimd, AtWorldAtIndexAndCellBoundsAreTheSameBitsInBothInstantiations) {
    CURVFLOW_SKIP_WITHOUT_AVX2();
    for (const GridCase& gc : gridCases()) {
        const LeafTable table(*gc.grid);
        ASSERT_FALSE(table.empty());
        const std::vector<Eigen::Vector3d> pts = testPoints(*gc.grid, 500, 3);
        for (const char* spec : kSetsOfEverySupport) {
            const FilterSet fs = FilterSet::fromSpec(spec);
            for (const LeafTable* t : {static_cast<const LeafTable*>(nullptr), &table}) {
                SCOPED_TRACE(testing::Message() << gc.name << ", " << spec << ", support "
                                                << fs.support() << (t ? ", table" : ", tree"));
                withBothProbes(*gc.grid, fs, t, [&](Probe& plain, Probe& avx2) {
                    int diffs = 0, bounds = 0;
                    for (Need need : {Need::Value, Need::Gradient, Need::Hessian}) {
                        for (const Eigen::Vector3d& x : pts) {
                            const Sample a =
                                plain.visit([&](auto& p) { return p.atWorld(x, need); });
                            const Sample b =
                                avx2.visit([&](auto& p) { return p.atWorld(x, need); });
                            diffs += bitDifferences(a, b);
                            const Eigen::Vector3d xi =
                                plain.visit([&](auto& p) { return p.indexFromWorld(x); });
                            diffs += bitDifferences(
                                plain.visit([&](auto& p) { return p.atIndex(xi, need); }),
                                avx2.visit([&](auto& p) { return p.atIndex(xi, need); }));
                        }
                    }
                    for (const Eigen::Vector3d& x : pts) {
                        double lo[2] = {0, 0}, hi[2] = {0, 0};
                        std::uint32_t flags[2] = {7, 7};
                        Probe* probes[2] = {&plain, &avx2};
                        bool ok[2];
                        for (int k = 0; k < 2; ++k) {
                            ok[k] = probes[k]->visit([&](auto& p) {
                                return p.cellValueBounds(p.indexFromWorld(x), lo[k], hi[k],
                                                         flags[k]);
                            });
                        }
                        EXPECT_EQ(ok[0], ok[1]);
                        diffs += !sameBits(lo[0], lo[1]) + !sameBits(hi[0], hi[1]) +
                                 (flags[0] != flags[1]);
                        bounds += ok[0];
                    }
                    EXPECT_EQ(diffs, 0);
                    EXPECT_GT(bounds, 100);
                    // both fetched the same footprints the same way
                    const auto fetches = [](Probe& p) {
                        return p.visit([](auto& q) { return q.fetchCount(); });
                    };
                    const auto tableFetches = [](Probe& p) {
                        return p.visit([](auto& q) { return q.tableFetchCount(); });
                    };
                    EXPECT_EQ(fetches(plain), fetches(avx2));
                    EXPECT_EQ(tableFetches(plain), tableFetches(avx2));
                    if (t) {
                        EXPECT_GT(tableFetches(avx2), 100u);
                    }
                });
            }
        }
    }
}

TEST(ProbeSimd, AtWorld4IsTheSameBitsInBothInstantiationsAndAsAtWorld) {
    CURVFLOW_SKIP_WITHOUT_AVX2();
    for (const GridCase& gc : gridCases()) {
        const LeafTable table(*gc.grid);
        const std::vector<Eigen::Vector3d> pts = testPoints(*gc.grid, 400, 9);
        for (const char* spec : kSetsOfEverySupport) {
            const FilterSet fs = FilterSet::fromSpec(spec);
            for (const LeafTable* t : {static_cast<const LeafTable*>(nullptr), &table}) {
                SCOPED_TRACE(testing::Message()
                             << gc.name << ", " << spec << (t ? ", table" : ", tree"));
                withBothProbes(*gc.grid, fs, t, [&](Probe& plain, Probe& avx2) {
                    int diffs = 0, blocks = 0;
                    for (Need need : {Need::Value, Need::Gradient, Need::Hessian}) {
                        for (int count : {4, 3, 1}) {
                            for (std::size_t first = 0; first + count <= pts.size();
                                 first += count) {
                                const Eigen::Vector3d* x[4];
                                for (int l = 0; l < count; ++l) x[l] = &pts[first + l];
                                SampleBlock a, b;
                                plain.visit([&](auto& p) { p.atWorld4(x, count, need, a); });
                                avx2.visit([&](auto& p) { p.atWorld4(x, count, need, b); });
                                EXPECT_EQ(a.count, count);
                                EXPECT_EQ(b.count, count);
                                for (int l = 0; l < count; ++l) {
                                    diffs += bitDifferences(a.sample(l), b.sample(l));
                                    // and each lane is atWorld's sample (the same
                                    // instantiation) where each row of J has at most two
                                    // non-zeros: with three, Eigen's J x in atWorld sums the z
                                    // row as p0 + (p1 + p2), atWorld4 as (p0 + p1) + p2
                                    if (!gc.axisAligned) continue;
                                    diffs += bitDifferences(b.sample(l), avx2.visit([&](auto& p) {
                                        return p.atWorld(*x[l], need);
                                    }));
                                    diffs += bitDifferences(a.sample(l), plain.visit([&](auto& p) {
                                        return p.atWorld(*x[l], need);
                                    }));
                                }
                                ++blocks;
                            }
                        }
                    }
                    EXPECT_EQ(diffs, 0);
                    EXPECT_GT(blocks, 1000);
                });
            }
        }
    }
}

/// Every named filter set on the rotated grid: the two contractions agree bit for bit.
TEST(ProbeSimd, PlainAndAvx2ContractionsAgreeBitForBit) {
    CURVFLOW_SKIP_WITHOUT_AVX2();
    const openvdb::FloatGrid::Ptr grid = rotatedMarschnerLobb();
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-0.7, 0.7);
    for (const std::string& spec : namedFilterSets()) {
        SCOPED_TRACE(spec);
        withBothProbes(*grid, FilterSet::fromSpec(spec), nullptr, [&](Probe& a, Probe& b) {
            for (int i = 0; i < 300; ++i) {
                const Eigen::Vector3d x(u(rng), u(rng), u(rng));
                const Sample sa = a.visit([&](auto& p) { return p.atWorld(x, Need::Hessian); });
                const Sample sb = b.visit([&](auto& p) { return p.atWorld(x, Need::Hessian); });
                EXPECT_TRUE(sameBits(sa.value, sb.value)) << sa.value << " vs " << sb.value;
                for (int k = 0; k < 3; ++k) EXPECT_TRUE(sameBits(sa.gradient[k], sb.gradient[k]));
                for (int k = 0; k < 9; ++k) EXPECT_TRUE(sameBits(sa.hessian(k), sb.hessian(k)));
                EXPECT_EQ(sa.flags, sb.flags);
            }
        });
    }
}

/// measureTable (atWorld4, then the curvature measures four lanes at a time: measure.cc's
/// curvatureCore4) in both instantiations: the same table bit for bit, for sets the vectors
/// take and sets they do not, on a narrow band and a dense volume.
TEST(MeasureTableSimd, PlainAndAvx2TablesAreTheSameBits) {
    CURVFLOW_SKIP_WITHOUT_AVX2();
    const TorusSdf torus(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 0.5, 0.22);
    SampleOptions band;
    band.bandWidth = 0.25;  // 7.5 voxels: wider than any footprint
    const openvdb::FloatGrid::Ptr grids[2] = {
        sampleFieldOnBox(torus, 61, Eigen::Vector3d::Constant(-1), Eigen::Vector3d::Constant(1),
                         band),
        rotatedMarschnerLobb()};
    // points near the torus (some beyond the band) and anywhere in the box
    std::mt19937 rng(8);
    std::uniform_real_distribution<double> ang(0, 2 * M_PI), off(-0.1, 0.1), u(-0.8, 0.8);
    std::vector<Eigen::Vector3d> pts(3001);
    for (std::size_t i = 0; i < pts.size(); ++i) {
        const double a = ang(rng), b = ang(rng), r = 0.22 + off(rng);
        pts[i] = i % 2 ? Eigen::Vector3d(u(rng), u(rng), u(rng))
                       : Eigen::Vector3d((0.5 + r * std::cos(b)) * std::cos(a),
                                         (0.5 + r * std::cos(b)) * std::sin(a), r * std::sin(b));
    }
    pts[5] = Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0.0, 0.0);
    for (int gi = 0; gi < 2; ++gi) {
        for (const char* spec : kSetsOfEverySupport) {
            for (const char* list : {"k1,k2,mean,gauss,total,flowline,curvedness,value,gradient,"
                                     "gradmag,normal,hessian,geomtensor",
                                     "mean", "shapeindex,kv,dir1,value"}) {
                SCOPED_TRACE(testing::Message() << "grid " << gi << ", " << spec << ", " << list);
                const MeasureSet set = MeasureSet::parse(list);
                const std::size_t columns = static_cast<std::size_t>(tableColumns(set));
                std::vector<double> table[2];
                const simd::Isa isas[2] = {simd::Isa::Scalar, simd::Isa::Avx2};
                for (int k = 0; k < 2; ++k) {
                    const simd::ScopedIsa scoped(isas[k]);
                    table[k].assign(pts.size() * columns, -7.0);
                    measureTable(*grids[gi], FilterSet::fromSpec(spec), set, Inside::Lower,
                                 pts.data(), pts.size(), table[k].data(),
                                 Eigen::Vector3d(0.3, -0.2, 1.0), {}, 257, true);
                }
                std::size_t differing = 0, unwritten = 0, clean = 0;
                for (std::size_t i = 0; i < table[0].size(); ++i) {
                    differing += !sameBits(table[0][i], table[1][i]);
                    unwritten += table[0][i] == -7.0;
                }
                for (std::size_t r = 0; r < pts.size(); ++r)
                    clean += table[0][r * columns + columns - 1] == 0.0;
                EXPECT_EQ(differing, 0u);
                EXPECT_EQ(unwritten, 0u);
                EXPECT_GT(clean, 200u);  // rows without flags: measured in the band
            }
        }
    }
}
