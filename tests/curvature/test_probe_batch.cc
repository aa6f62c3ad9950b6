// SPDX-License-Identifier: Apache-2.0
/// @file tests/curvature/test_probe_batch.cc
/// @brief measureTable's locality order: a stable Morton-order permutation (checked against a
/// bit-by-bit interleave), far points last, and the table it gives identical to the
/// given-order table, bit for bit, on 1 and 2 threads.
#include <gtest/gtest.h>

#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <tuple>

#include "curvature/fields.h"
#include "curvature/kernel.h"
#include "curvature/measure.h"
#include "curvature/probe_batch.h"

using namespace curvflow;
using namespace curvflow::curvature;

namespace {

/// Morton code by the definition: bit b of axis a goes to bit 3 b + a.
std::uint64_t mortonNaive(const std::int64_t c[3]) {
    std::uint64_t k = 0;
    for (int b = 0; b < 21; ++b) {
        for (int a = 0; a < 3; ++a) k |= ((static_cast<std::uint64_t>(c[a]) >> b) & 1u) << (3 * b + a);
    }
    return k;
}

}  // namespace

TEST(LocalityOrder, IsAStableMortonPermutationWithFarPointsLast) {
    // an anisotropic map; points spread over 60-90 cells per axis, with repeats
    const Eigen::Matrix3d J = Eigen::Vector3d(9.0, 11.0, 7.5).asDiagonal();
    const Eigen::Vector3d offset(-3.2, 40.1, 5.0);
    std::mt19937 rng(2);
    std::uniform_real_distribution<double> u(-4.0, 4.0);
    std::vector<Eigen::Vector3d> pts(20000);
    for (auto& p : pts) p = Eigen::Vector3d(u(rng), u(rng), u(rng));
    for (int i = 0; i < 500; ++i) pts[i * 7 + 3] = pts[i * 7];  // same cell, later index
    pts[1] = Eigen::Vector3d(6.5, 7.0, 5.0);     // beyond the sampled box: clamped in
    pts[2] = Eigen::Vector3d(-6.0, -4.5, -9.0);
    pts[17] = Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0, 0);
    pts[4242] = Eigen::Vector3d(1e12, 0, 0);
    const LocalityOrder order = localityOrder(J, offset, pts.data(), pts.size());
    ASSERT_EQ(order.size(), pts.size());
    std::vector<int> seen(pts.size(), 0);
    for (std::size_t k = 0; k < order.size(); ++k) ++seen[order[k]];
    EXPECT_TRUE(std::all_of(seen.begin(), seen.end(), [](int s) { return s == 1; }));
    // the two far points last, in their given order
    EXPECT_EQ(order[order.size() - 2], 17u);
    EXPECT_EQ(order[order.size() - 1], 4242u);
    // cells relative to the documented origin: the leaf-aligned lowest cell of points
    // 0, 16, 32, ...; width the next power of two above their extent; others clamped in
    auto cell = [&](std::size_t i, std::int64_t c[3]) {
        const Eigen::Vector3d x = J * pts[i] + offset;
        for (int a = 0; a < 3; ++a) c[a] = static_cast<std::int64_t>(std::floor(x[a]));
    };
    std::int64_t lo[3] = {std::numeric_limits<std::int64_t>::max(),
                          std::numeric_limits<std::int64_t>::max(),
                          std::numeric_limits<std::int64_t>::max()};
    std::int64_t hi[3] = {std::numeric_limits<std::int64_t>::min(),
                          std::numeric_limits<std::int64_t>::min(),
                          std::numeric_limits<std::int64_t>::min()};
    for (std::size_t i = 0; i < pts.size(); i += 16) {
        std::int64_t c[3];
        cell(i, c);
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], c[a]);
            hi[a] = std::max(hi[a], c[a]);
        }
    }
    std::int64_t width = 1;
    for (int a = 0; a < 3; ++a) {
        lo[a] = static_cast<std::int64_t>(std::floor(lo[a] / 8.0)) * 8;
        while (width <= hi[a] - lo[a]) width *= 2;
    }
    int clamped = 0;
    std::uint64_t prevKey = 0;
    std::uint32_t prevIndex = 0;
    int ties = 0;
    for (std::size_t k = 0; k + 2 < order.size(); ++k) {
        std::int64_t c[3];
        cell(order[k], c);
        for (int a = 0; a < 3; ++a) {
            const std::int64_t r = std::clamp<std::int64_t>(c[a] - lo[a], 0, width - 1);
            clamped += r != c[a] - lo[a];
            c[a] = r;
        }
        const std::uint64_t key = mortonNaive(c);
        if (k > 0) {
            ASSERT_LE(prevKey, key) << "at " << k;
            if (key == prevKey) {
                EXPECT_LT(prevIndex, order[k]);  // stable
                ++ties;
            }
        }
        prevKey = key;
        prevIndex = order[k];
    }
    EXPECT_GE(ties, 500);
    EXPECT_GT(clamped, 0);  // the sampled box missed some cells: the clamp was exercised
}

TEST(LocalityOrder, MeasureTableIsTheSameInEitherOrderOnAnyThreadCount) {
    const openvdb::FloatGrid::Ptr grid =
        sampleFieldOnBox(MarschnerLobb(), 41, Eigen::Vector3d::Constant(-1), Eigen::Vector3d::Constant(1));
    std::mt19937 rng(9);
    std::uniform_real_distribution<double> u(-0.95, 0.95);
    std::vector<Eigen::Vector3d> pts(3 * kLocalitySortMin);
    for (auto& p : pts) p = Eigen::Vector3d(u(rng), u(rng), u(rng));
    pts[5] = Eigen::Vector3d(3.0, 0.0, 0.0);  // outside the volume: flagged either way
    const MeasureSet set = MeasureSet::parse("value,gradient,k1,k2,flowline");
    const std::size_t n = pts.size() * tableColumns(set);
    std::vector<double> given(n), local(n), local2(n);
    const FilterSet fs = FilterSet::fromSpec("bspline3");
    measureTable(*grid, fs, set, Inside::Higher, pts.data(), pts.size(), given.data(),
                 Eigen::Vector3d(0, 0, 1), {}, 1000, false);
    measureTable(*grid, fs, set, Inside::Higher, pts.data(), pts.size(), local.data(),
                 Eigen::Vector3d(0, 0, 1), {}, 1000, true);
    tbb::task_arena(2).execute([&] {
        measureTable(*grid, fs, set, Inside::Higher, pts.data(), pts.size(), local2.data(),
                     Eigen::Vector3d(0, 0, 1), {}, 1000, true);
    });
    EXPECT_EQ(std::memcmp(given.data(), local.data(), n * sizeof(double)), 0);
    EXPECT_EQ(std::memcmp(given.data(), local2.data(), n * sizeof(double)), 0);
    EXPECT_NE(given[5 * tableColumns(set) + tableColumns(set) - 1], 0.0);  // point 5's flags
}

TEST(LocalityOrder, RandomPointsAreNotCoherentSortedOnesAre) {
    const Eigen::Matrix3d J = Eigen::Matrix3d::Identity() * 20.0;  // 0.05 world units a voxel
    const Eigen::Vector3d offset = Eigen::Vector3d::Constant(20.0);
    std::mt19937 rng(4);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::vector<Eigen::Vector3d> pts(50000);
    for (auto& p : pts) p = Eigen::Vector3d(u(rng), u(rng), u(rng));
    EXPECT_FALSE(alreadyCoherent(J, offset, pts.data(), pts.size()));
    const LocalityOrder order = localityOrder(J, offset, pts.data(), pts.size());
    std::vector<Eigen::Vector3d> sorted(pts.size());
    for (std::size_t k = 0; k < pts.size(); ++k) sorted[k] = pts[order[k]];
    EXPECT_TRUE(alreadyCoherent(J, offset, sorted.data(), sorted.size()));
    // points along one ray (a renderer's samples): coherent
    std::vector<Eigen::Vector3d> ray(5000);
    for (std::size_t k = 0; k < ray.size(); ++k) ray[k] = Eigen::Vector3d(-0.9, 0.1, 0.2) + 3.6e-4 * k * Eigen::Vector3d(1, 0.2, 0.1);
    EXPECT_TRUE(alreadyCoherent(J, offset, ray.data(), ray.size()));
}

TEST(LocalityOrder, ARasterSortedListIsKeptWhenItsSweepFitsInCache) {
    // Random points sorted by cell in (z, y, x) and in (x, y, z) order: coherent in a 161^3
    // volume (8 planes of 161 x 161 floats: 0.8 MB), not in a 4000^3 one (512 MB), and not
    // once shuffled.
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::vector<Eigen::Vector3d> pts(20000);
    for (auto& p : pts) p = Eigen::Vector3d(u(rng), u(rng), u(rng));
    for (double cellsAcross : {161.0, 4000.0}) {
        const Eigen::Matrix3d J = Eigen::Matrix3d::Identity() * (cellsAcross / 2.0);
        const Eigen::Vector3d offset = Eigen::Vector3d::Constant(cellsAcross / 2.0);
        auto cell = [&](const Eigen::Vector3d& p) {
            const Eigen::Vector3d x = J * p + offset;
            return Eigen::Vector3i(int(std::floor(x[0])), int(std::floor(x[1])), int(std::floor(x[2])));
        };
        for (bool zyx : {true, false}) {
            std::vector<Eigen::Vector3d> sorted = pts;
            std::sort(sorted.begin(), sorted.end(), [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
                const Eigen::Vector3i ca = cell(a), cb = cell(b);
                return zyx ? std::make_tuple(ca[2], ca[1], ca[0]) < std::make_tuple(cb[2], cb[1], cb[0])
                           : std::make_tuple(ca[0], ca[1], ca[2]) < std::make_tuple(cb[0], cb[1], cb[2]);
            });
            EXPECT_EQ(alreadyCoherent(J, offset, sorted.data(), sorted.size()), cellsAcross < 1000.0)
                << cellsAcross << (zyx ? " zyx" : " xyz");
            std::shuffle(sorted.begin(), sorted.end(), rng);
            EXPECT_FALSE(alreadyCoherent(J, offset, sorted.data(), sorted.size())) << cellsAcross;
        }
    }
}

TEST(MeasureTable, RowsAreAtWorldThenEvaluateBitForBit) {
    // measureTable probes four points into one SampleBlock (ProbeT::atWorld4) and evaluates
    // the block in vectors (evaluateBlock). Each row must be evaluate(atWorld(point)) exactly:
    // on a sheared, rotated, anisotropic narrow band (the general chain rule, band-edge flags)
    // and a dense axis-aligned volume (the short one, the leaf table's branch-free fetch),
    // for sets the vectors take and sets they do not, with blocks cut short by task ends.
    const TorusSdf torus(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.2, 0.3, 1.0).normalized(), 0.5, 0.22);
    openvdb::math::Mat4d m = openvdb::math::Mat4d::identity();
    m.preScale(openvdb::Vec3d(0.021, 0.018, 0.03));
    m.preShear(openvdb::math::X_AXIS, openvdb::math::Y_AXIS, 0.15);
    m.preRotate(openvdb::math::Z_AXIS, 0.4);
    const openvdb::math::Transform::Ptr sheared = openvdb::math::Transform::createLinearTransform(m);
    SampleOptions band;
    band.bandWidth = 0.08;
    const openvdb::FloatGrid::Ptr grids[2] = {
        sampleField(torus, *sheared, openvdb::CoordBBox(openvdb::Coord(-50), openvdb::Coord(50)), band),
        sampleFieldOnBox(MarschnerLobb(), 41, Eigen::Vector3d::Constant(-1), Eigen::Vector3d::Constant(1))};
    std::mt19937 rng(4);
    std::uniform_real_distribution<double> ang(0, 2 * M_PI), off(-0.1, 0.1), u(-0.97, 0.97);
    for (int gi = 0; gi < 2; ++gi) {
        const openvdb::FloatGrid& grid = *grids[gi];
        std::vector<Eigen::Vector3d> pts(5003);
        for (auto& p : pts) {
            if (gi == 0) {  // near the torus, some beyond the band
                const double a = ang(rng), b = ang(rng), s = 0.22 + off(rng);
                p = Eigen::Vector3d((0.5 + s * std::cos(b)) * std::cos(a),
                                    (0.5 + s * std::cos(b)) * std::sin(a), s * std::sin(b));
            } else {
                p = Eigen::Vector3d(u(rng), u(rng), u(rng));
            }
        }
        pts[7] = Eigen::Vector3d(5.0, 0.0, 0.0);                                    // outside
        pts[8] = Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0.0, 0.0);  // not a point
        pts[9] = Eigen::Vector3d(1e300, 0.0, 0.0);                                  // absurdly far
        for (const char* list : {"value", "gradient,gradmag", "k1,k2,flowline,value,hessian,normal",
                                 "total,mean,gauss,curvedness", "kv,mean", "shapeindex"}) {
            const MeasureSet set = MeasureSet::parse(list);
            const std::size_t columns = static_cast<std::size_t>(tableColumns(set));
            const FilterSet fs = FilterSet::fromSpec(gi == 0 ? "c4hexic" : "bspline3");
            std::vector<double> table(pts.size() * columns, -7.0);
            measureTable(grid, fs, set, Inside::Lower, pts.data(), pts.size(), table.data(),
                         Eigen::Vector3d(0.3, -0.2, 1.0), {}, 1001, true);
            Probe probe(grid, fs);
            std::size_t mismatches = 0, flagged = 0;
            probe.visit([&](auto& p) {
                for (std::size_t i = 0; i < pts.size(); ++i) {
                    const MeasureValues v = evaluate(p.atWorld(pts[i], set.maxNeed()), set,
                                                     Inside::Lower, Eigen::Vector3d(0.3, -0.2, 1.0));
                    const double* row = table.data() + i * columns;
                    std::size_t c = 0;
                    for (Measure me : set.askedList()) {
                        for (int k = 0; k < componentCount(me); ++k, ++c) {
                            const double want = v.components(me)[k];
                            mismatches += std::memcmp(&want, row + c, sizeof want) != 0;
                        }
                    }
                    mismatches += row[c] != static_cast<double>(v.flags);
                    flagged += v.flags != kProbeOk;
                }
            });
            EXPECT_EQ(mismatches, 0u) << list << " on grid " << gi;
            EXPECT_GE(flagged, 3u) << list;  // at least the three non-points
            if (gi == 0) {
                EXPECT_GT(flagged, 100u) << list;  // and band-edge footprints
            }
        }
    }
}
