// SPDX-License-Identifier: Apache-2.0
/// Narrow-band maintenance (narrow_band.h): the band's nearest edge, the renormalisation
/// schemes, the in-place renormalisation and the band rebuild against OpenVDB's
/// LevelSetTracker bit for bit, and the eikonal kernel's plain and AVX2 instantiations
/// against each other.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "curvature/util/error.h"
#include "curvature/util/simd.h"
#include "levelset/narrow_band.h"
#include "levelset/scenes.h"
#include "levelset_test_support.h"

using namespace curvflow;
using namespace curvflow::levelset;
using namespace curvflow::levelset::test;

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

/// The instruction sets this CPU runs: scalar, and AVX2 where it has it.
std::vector<simd::Isa> isas() {
    std::vector<simd::Isa> out = {simd::Isa::Scalar};
    if (simd::cpuBest() == simd::Isa::Avx2) out.push_back(simd::Isa::Avx2);
    return out;
}

/// Every renormalisation case the bit-for-bit tests cover: each scheme, 1 and 3 iterations,
/// serial and threaded, the plain and the AVX2 kernel; `body(scheme, iterations, threaded,
/// label)` runs with that kernel active.
template <class BodyT>
void forEachRenormCase(const std::string& scene, const BodyT& body) {
    for (simd::Isa isa : isas()) {
        const simd::ScopedIsa use(isa);
        for (RenormScheme scheme :
             {RenormScheme::Hjweno5, RenormScheme::Second, RenormScheme::First}) {
            for (int iterations : {1, 3}) {
                for (bool threaded : {false, true}) {
                    body(scheme, iterations, threaded,
                         scene + " " + renormSchemeName(scheme) + " x" +
                             std::to_string(iterations) + (threaded ? " threaded " : " serial ") +
                             simd::name(isa));
                }
            }
        }
    }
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

TEST(NarrowBand, RenormSchemesParseAndEachRestoresADistance) {
    EXPECT_EQ(parseRenormScheme("hjweno5"), RenormScheme::Hjweno5);
    EXPECT_EQ(parseRenormScheme("second"), RenormScheme::Second);
    EXPECT_EQ(parseRenormScheme("first"), RenormScheme::First);
    for (RenormScheme s : {RenormScheme::Hjweno5, RenormScheme::Second, RenormScheme::First}) {
        EXPECT_EQ(parseRenormScheme(renormSchemeName(s)), s);
    }
    EXPECT_THROW(parseRenormScheme("weno3"), ConfigError);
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

TEST(NarrowBand, PlainAndAvx2EikonalStepsGiveTheSameBits) {
    // The in-place renormalisation's kernel (the tracker's upwind eikonal step, eight voxels
    // of a row at a time) in its plain instantiation and in AVX2: every voxel's bits, active
    // or not, for each scheme, with and without the band rebuild, on a scene whose voxels
    // all move (a distance stretched by 1.3 and shifted by 0.6 voxel).
    if (simd::cpuBest() != simd::Isa::Avx2) GTEST_SKIP() << "no AVX2 on this CPU";
    openvdb::FloatGrid::Ptr phi = makeScene("csg,voxels=40,noise=0.5,seed=3");
    resizeBand(*phi, 4);
    const float shift = 0.6f * float(phi->voxelSize()[0]);
    for (auto it = phi->beginValueOn(); it; ++it) it.setValue(*it * 1.3f + shift);
    for (RenormScheme scheme : {RenormScheme::Hjweno5, RenormScheme::Second, RenormScheme::First}) {
        for (bool rebuild : {false, true}) {
            const auto plain = phi->deepCopy(), avx2 = phi->deepCopy();
            {
                const simd::ScopedIsa scalar(simd::Isa::Scalar);
                if (rebuild) renormalize(*plain, 2, true, scheme);
                else renormalizeInPlace(*plain, 2, true, scheme);
            }
            if (rebuild) renormalize(*avx2, 2, true, scheme);
            else renormalizeInPlace(*avx2, 2, true, scheme);
            const std::string what =
                std::string(renormSchemeName(scheme)) + (rebuild ? " rebuilt" : " in place");
            EXPECT_EQ(differingBits(*plain, *avx2), 0u) << what;
            EXPECT_GT(differingVoxels(*plain, *phi), plain->activeVoxelCount() / 2) << what;
        }
    }
}
