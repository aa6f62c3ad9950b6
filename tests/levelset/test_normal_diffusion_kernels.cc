// SPDX-License-Identifier: Apache-2.0
/// The normal-map flow's kernels one by one (levelset/normal_diffusion_kernels.h) on the
/// inner band's rows (levelset/band_layout.h): analytic answers on a sphere and on constant
/// fields, the rows' layout, and each kernel's plain and AVX2 instantiations bit for bit on
/// the same inputs, including the voxels next to the inner band's edge.
#include <gtest/gtest.h>

#include <openvdb/tree/LeafManager.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "curvature/util/simd.h"
#include "levelset/band_layout.h"
#include "levelset/narrow_band.h"
#include "levelset/normal_diffusion_kernels.h"
#include "levelset/scenes.h"
#include "levelset_test_support.h"

using namespace curvflow;
using namespace curvflow::levelset;
using namespace curvflow::levelset::detail;

namespace {

/// A level set with the flow's band (half-width 4), its flat band and its inner rows.
struct Band {
    openvdb::FloatGrid::Ptr grid;
    FlatBand flat;
    InnerRows rows;
    double dx = 0.0;
    explicit Band(openvdb::FloatGrid::Ptr g) : grid(std::move(g)), dx(grid->voxelSize()[0]) {
        flat.build(*grid, true);
        flat.load(true);
        rows.select(flat, 3.5f * float(dx), true);
    }
    std::size_t n8() const { return 8 * rows.rows(); }
    /// Whether lane z of row r is an inner voxel.
    bool inner(std::size_t r, int z) const { return (rows.lanes[r] >> z) & 1u; }
};

openvdb::FloatGrid::Ptr scene(const std::string& spec, float steepness = 1.f) {
    openvdb::FloatGrid::Ptr g = makeScene(spec);
    resizeBand(*g, 4);
    if (steepness != 1.f) {
        for (auto it = g->beginValueAll(); it; ++it) it.setValue(steepness * *it);
    }
    return g;
}

bool sameBits(const float* a, const float* b, std::size_t n) {
    return std::memcmp(a, b, n * sizeof(float)) == 0;
}
bool sameBits(const NormalField& a, const NormalField& b) {
    return a.size() == b.size() && sameBits(a.x.data(), b.x.data(), a.size()) &&
           sameBits(a.y.data(), b.y.data(), a.size()) && sameBits(a.z.data(), b.z.data(), a.size());
}
/// The lanes that are not inner voxels hold +0 (the kernels' promise to their neighbours).
std::size_t nonzeroOutsideLanes(const Band& band, const float* f) {
    std::size_t bad = 0;
    for (std::size_t r = 0; r < band.rows.rows(); ++r) {
        for (int z = 0; z < 8; ++z) {
            std::uint32_t bits;
            std::memcpy(&bits, f + 8 * r + std::size_t(z), sizeof bits);
            bad += !band.inner(r, z) && bits != 0u;
        }
    }
    return bad;
}

/// Every output of the flow's field kernels for one instantiation, from the same inputs.
struct Outputs {
    NormalField n0, grad, diffused, diffusedG;
    BigVector<float> normGrad, phi, g, div, kappa, weights, weightsG;
};
Outputs runKernels(const FlowKernels& k, const Band& band, std::size_t blockRows) {
    const std::size_t n8 = band.n8(), rows = band.rows.rows();
    Outputs o;
    o.n0.resize(n8);
    o.grad.resize(n8);
    o.diffused.resize(n8);
    o.diffusedG.resize(n8);
    for (BigVector<float>* f : {&o.normGrad, &o.phi, &o.g, &o.div, &o.kappa}) f->resize(n8);
    o.weights.resize(4 * n8);
    o.weightsG.resize(4 * n8);
    // in blocks of blockRows rows, as the flow splits them across threads
    auto blocks = [&](const auto& body) {
        for (std::size_t b = 0; b < rows; b += blockRows) body(b, std::min(rows, b + blockRows));
    };
    const float invDx = float(1.0 / band.dx);
    const NormalsOut out{&o.n0, o.normGrad.data(), o.phi.data(), &o.grad};
    blocks([&](std::size_t b, std::size_t e) { k.normals(band.flat, band.rows, 1.0 / band.dx, out, b, e); });
    blocks([&](std::size_t b, std::size_t e) { k.conductance(band.rows, o.n0, 50.f, o.g.data(), b, e); });
    blocks([&](std::size_t b, std::size_t e) { k.divergence(band.rows, o.n0, invDx, o.div.data(), b, e); });
    blocks([&](std::size_t b, std::size_t e) { k.weights(band.rows, nullptr, o.weights.data(), b, e); });
    blocks([&](std::size_t b, std::size_t e) { k.weights(band.rows, o.g.data(), o.weightsG.data(), b, e); });
    blocks([&](std::size_t b, std::size_t e) { k.diffuse(band.rows, o.weights.data(), o.n0, o.diffused, b, e); });
    blocks([&](std::size_t b, std::size_t e) { k.diffuse(band.rows, o.weightsG.data(), o.n0, o.diffusedG, b, e); });
    const float limit = float(1.5 * band.dx);
    blocks([&](std::size_t b, std::size_t e) {
        k.compactCurvature(band.flat, band.rows, o.phi.data(), o.grad, limit, invDx, o.kappa.data(), b, e);
    });
    return o;
}

/// Inner voxels within 1.5 voxels of the interface with a face neighbour that is not an inner
/// voxel (the compact curvature takes them one by one), counted on the flat band.
std::size_t nearTheInnerEdge(const Band& band) {
    const float inner = 3.5f * float(band.dx), near = 1.5f * float(band.dx);
    std::size_t n = 0;
    for (std::size_t i = 0; i < band.flat.size(); ++i) {
        if (!(std::abs(band.flat.phi[i]) < near)) continue;
        bool missing = false;
        for (std::int32_t j : band.flat.nb[i]) {
            missing = missing || j == std::int32_t(i) || !(std::abs(band.flat.phi[std::size_t(j)]) < inner);
        }
        n += missing;
    }
    return n;
}

}  // namespace

TEST(NormalDiffusionKernels, RowsHoldTheInnerBandInFlatBandOrder) {
    const Band band(scene("torus,voxels=32,noise=0.5,seed=3"));
    const InnerRows& rows = band.rows;
    ASSERT_GT(rows.rows(), 1u);
    EXPECT_EQ(rows.lanes[0], 0u);  // the empty row
    std::size_t count = 0;
    std::int32_t last = -1;
    for (std::size_t r = 1; r < rows.rows(); ++r) {
        ASSERT_NE(rows.lanes[r], 0u) << r;
        EXPECT_EQ(std::size_t(rows.first[r]), count) << r;
        for (int z = 0; z < 8; ++z) {
            const std::int32_t i = rows.voxel[8 * r + std::size_t(z)];
            // every lane names a voxel of the row: leaf, x and y; inner lanes at offset z
            EXPECT_EQ(band.flat.slot[std::size_t(i)] >> 3, band.flat.slot[std::size_t(rows.voxel[8 * r])] >> 3);
            if (!band.inner(r, z)) continue;
            EXPECT_EQ(band.flat.slot[std::size_t(i)] & 7u, unsigned(z));
            EXPECT_LT(std::abs(band.flat.phi[std::size_t(i)]), 3.5f * float(band.dx));
            EXPECT_GT(i, last);  // FlatBand order
            last = i;
            EXPECT_EQ(rows.rowOf(count), r);
            ++count;
        }
    }
    EXPECT_EQ(count, rows.count);
    std::size_t expected = 0;
    for (std::size_t i = 0; i < band.flat.size(); ++i) expected += std::abs(band.flat.phi[i]) < 3.5f * float(band.dx);
    EXPECT_EQ(count, expected);
    // The neighbour rows: +x of the -x neighbour is the row itself (where both exist).
    for (std::size_t r = 1; r < rows.rows(); ++r) {
        for (int a = 0; a < 3; ++a) {
            const std::size_t m = std::size_t(rows.nb[std::size_t(2 * a)][r]);
            if (m != 0) EXPECT_EQ(std::size_t(rows.nb[std::size_t(2 * a + 1)][m]), r);
        }
    }
}

TEST(NormalDiffusionKernels, NormalsDivergenceAndCompactCurvatureOfASphere) {
    // On the unit sphere's distance: N0 = x / |x|, |grad phi| = 1, and div N0 and the compact
    // curvature are kappa = 2 / |x| near the interface (to discretisation error); phi is
    // copied as it is.
    const Band band(scene("sphere,voxels=48"));
    openvdb::tree::LeafManager<const openvdb::FloatTree> leafs(band.grid->tree());
    for (simd::Isa isa : {simd::Isa::Scalar, simd::cpuBest()}) {
        const Outputs o = runKernels(flowKernels(isa), band, 64);
        std::size_t checked = 0;
        double worstN = 0.0, worstGrad = 0.0, worstDiv = 0.0, worstCompact = 0.0;
        for (std::size_t r = 1; r < band.rows.rows(); ++r) {
            for (int z = 0; z < 8; ++z) {
                const std::size_t s = 8 * r + std::size_t(z);
                if (!band.inner(r, z)) continue;
                const std::int32_t i = band.rows.voxel[s];
                ASSERT_EQ(o.phi[s], band.flat.phi[std::size_t(i)]);
                const openvdb::Vec3d n(o.n0.x[s], o.n0.y[s], o.n0.z[s]);
                ASSERT_NEAR(n.length(), 1.0, 1e-6);
                if (!(std::abs(o.phi[s]) < 0.5 * band.dx)) continue;
                const std::uint32_t slot = band.flat.slot[std::size_t(i)], offset = slot & 511u;
                const openvdb::Coord ijk = leafs.leaf(slot >> 9).origin().offsetBy(
                    int(offset >> 6), int((offset >> 3) & 7u), int(offset & 7u));
                const openvdb::Vec3d x = band.grid->indexToWorld(ijk);
                const double kappa = 2.0 / x.length();
                worstN = std::max(worstN, 1.0 - n.dot(x / x.length()));
                worstGrad = std::max(worstGrad, std::abs(o.normGrad[s] - 1.0));
                worstDiv = std::max(worstDiv, std::abs(o.div[s] - kappa) / kappa);
                worstCompact = std::max(worstCompact, std::abs(o.kappa[s] - kappa) / kappa);
                ++checked;
            }
        }
        std::printf("[sphere kernels, %s] %zu interface voxels: 1 - N0.x/|x| <= %.2g, "
                    "| |grad phi| - 1 | <= %.2g, relative error of div N0 <= %.2g, of kappa_c "
                    "<= %.2g\n", simd::name(isa), checked, worstN, worstGrad, worstDiv, worstCompact);
        EXPECT_GT(checked, 1000u);
        EXPECT_LT(worstN, 1e-3);
        EXPECT_LT(worstGrad, 0.02);
        EXPECT_LT(worstDiv, 0.05);
        EXPECT_LT(worstCompact, 0.05);
        for (const float* f : {o.n0.x.data(), o.n0.y.data(), o.n0.z.data(), o.normGrad.data(),
                               o.phi.data(), o.grad.x.data(), o.div.data(), o.kappa.data()}) {
            EXPECT_EQ(nonzeroOutsideLanes(band, f), 0u);
        }
    }
}

TEST(NormalDiffusionKernels, ConstantNormalsHaveConductanceOneAndNoDivergence) {
    // A constant unit field: every difference is 0 (also one-sided at the inner band's edge,
    // where a missing neighbour reads as the voxel itself), so v^2 = 0, g = e^0 = 1 exactly,
    // div N = 0 exactly, and a diffusion sub-step (weights summing to 1) leaves it unit.
    const Band band(scene("csg,voxels=32,noise=0.5,seed=7"));
    const std::size_t n8 = band.n8();
    const float c[3] = {0.6f, 0.f, -0.8f};
    NormalField n;
    n.resize(n8);
    for (std::size_t r = 0; r < band.rows.rows(); ++r) {
        for (int z = 0; z < 8; ++z) {
            for (int a = 0; a < 3; ++a) n[a][8 * r + std::size_t(z)] = band.inner(r, z) ? c[a] : 0.f;
        }
    }
    for (simd::Isa isa : {simd::Isa::Scalar, simd::cpuBest()}) {
        const FlowKernels& k = flowKernels(isa);
        BigVector<float> g(n8), div(n8), w(4 * n8);
        NormalField out;
        out.resize(n8);
        k.conductance(band.rows, n, 50.f, g.data(), 0, band.rows.rows());
        k.divergence(band.rows, n, float(1.0 / band.dx), div.data(), 0, band.rows.rows());
        k.weights(band.rows, g.data(), w.data(), 0, band.rows.rows());
        k.diffuse(band.rows, w.data(), n, out, 0, band.rows.rows());
        for (std::size_t r = 1; r < band.rows.rows(); ++r) {
            for (int z = 0; z < 8; ++z) {
                const std::size_t s = 8 * r + std::size_t(z);
                if (!band.inner(r, z)) continue;
                ASSERT_EQ(g[s], 1.f) << simd::name(isa);
                ASSERT_EQ(div[s], 0.f) << simd::name(isa);
                for (int a = 0; a < 3; ++a) ASSERT_NEAR(out[a][s], c[a], 1e-6) << simd::name(isa);
            }
        }
        EXPECT_EQ(nonzeroOutsideLanes(band, g.data()), 0u);
        EXPECT_EQ(nonzeroOutsideLanes(band, div.data()), 0u);
    }
}

TEST(NormalDiffusionKernels, PlainAndAvx2GiveTheSameBits) {
    // Each field kernel in both instantiations on the same inputs, all rows at once and in
    // blocks of 5 rows (a block boundary anywhere): every output float bit for bit. The steep
    // csg has voxels near the interface with face neighbours outside the inner band, which
    // the compact curvature takes one by one.
    if (simd::cpuBest() != simd::Isa::Avx2) GTEST_SKIP() << "no AVX2 on this CPU";
    for (float steepness : {1.f, 2.5f}) {
        const Band band(scene("csg,voxels=32,noise=0.5,seed=3", steepness));
        if (steepness > 1.f) EXPECT_GT(nearTheInnerEdge(band), 100u);
        const Outputs p = runKernels(flowKernels(simd::Isa::Scalar), band, band.rows.rows());
        for (std::size_t block : {band.rows.rows(), std::size_t(5)}) {
            const Outputs a = runKernels(flowKernels(simd::Isa::Avx2), band, block);
            const std::string what = "steepness " + std::to_string(steepness) + " block " + std::to_string(block);
            EXPECT_TRUE(sameBits(p.n0, a.n0)) << what;
            EXPECT_TRUE(sameBits(p.grad, a.grad)) << what;
            EXPECT_TRUE(sameBits(p.normGrad.data(), a.normGrad.data(), band.n8())) << what;
            EXPECT_TRUE(sameBits(p.phi.data(), a.phi.data(), band.n8())) << what;
            EXPECT_TRUE(sameBits(p.g.data(), a.g.data(), band.n8())) << what;
            EXPECT_TRUE(sameBits(p.div.data(), a.div.data(), band.n8())) << what;
            EXPECT_TRUE(sameBits(p.weights.data(), a.weights.data(), 4 * band.n8())) << what;
            EXPECT_TRUE(sameBits(p.weightsG.data(), a.weightsG.data(), 4 * band.n8())) << what;
            EXPECT_TRUE(sameBits(p.diffused, a.diffused)) << what;
            EXPECT_TRUE(sameBits(p.diffusedG, a.diffusedG)) << what;
            EXPECT_TRUE(sameBits(p.kappa.data(), a.kappa.data(), band.n8())) << what;
        }
        // the conductance is not trivially 1 here (a test of the exponential, not of a mask)
        std::size_t below = 0;
        for (float v : p.g) below += v > 0.f && v < 0.9f;
        EXPECT_GT(below, 100u);
    }
}

namespace {
/// The refit on `band` (which it modifies: the flat band's phi and the grid) with the inputs
/// `o`, over inner voxels [lo, hi) in blocks of `block` (or at the given splits).
std::vector<ChangeSums> refitOn(const FlowKernels& k, Band& band, const Outputs& o, bool aniso,
                                const std::vector<std::size_t>& splits) {
    const RefitArgs args{&band.rows,         band.flat.phi.data(), band.flat.value.data(),
                         o.phi.data(),       o.div.data(),         o.kappa.data(),
                         o.normGrad.data(),  aniso ? o.g.data() : nullptr,
                         aniso ? o.kappa.data() : nullptr, band.dx * band.dx / 6.0 * 0.9,
                         band.dx,            1.5 * band.dx};
    std::vector<ChangeSums> sums(splits.size() - 1);
    for (std::size_t j = 0; j + 1 < splits.size(); ++j) k.refit(args, splits[j], splits[j + 1], sums[j]);
    return sums;
}
std::vector<std::size_t> blocksOf(std::size_t n, std::size_t block) {
    std::vector<std::size_t> s;
    for (std::size_t b = 0; b < n; b += block) s.push_back(b);
    s.push_back(n);
    return s;
}
}  // namespace

TEST(NormalDiffusionKernels, RefitPlainAndAvx2AndAnySplitOfTheVoxels) {
    // The refit (phi += dt |grad phi| force, written to the flat band and the leaf buffers, and
    // the change statistics) in both instantiations on copies of one band: the same values
    // and the same sums, block by block. Split at inner indices inside rows, it updates every
    // voxel once and counts every interface voxel once.
    const openvdb::FloatGrid::Ptr input = scene("csg,voxels=32,noise=0.5,seed=3");
    const Band reference(input->deepCopy());
    const Outputs o = runKernels(flowKernels(simd::Isa::Scalar), reference, reference.rows.rows());
    const std::size_t n = reference.rows.count;
    ASSERT_GT(n, 3 * kBlock);
    for (bool aniso : {false, true}) {
        Band plain(input->deepCopy()), avx2(input->deepCopy()), split(input->deepCopy());
        const std::vector<ChangeSums> sp = refitOn(flowKernels(simd::Isa::Scalar), plain, o, aniso, blocksOf(n, kBlock));
        const std::vector<ChangeSums> sa = refitOn(flowKernels(simd::cpuBest()), avx2, o, aniso, blocksOf(n, kBlock));
        ASSERT_EQ(sp.size(), sa.size());
        ChangeSums total;
        for (std::size_t j = 0; j < sp.size(); ++j) {
            EXPECT_TRUE(test::sameBits(sp[j].sumSq, sa[j].sumSq)) << "block " << j;
            EXPECT_TRUE(test::sameBits(sp[j].maxAbs, sa[j].maxAbs)) << "block " << j;
            EXPECT_EQ(sp[j].count, sa[j].count) << "block " << j;
            EXPECT_TRUE(sp[j].finite && sa[j].finite);
            total.count += sp[j].count;
            total.maxAbs = std::max(total.maxAbs, sp[j].maxAbs);
        }
        EXPECT_TRUE(sameBits(plain.flat.phi.data(), avx2.flat.phi.data(), plain.flat.size()));
        EXPECT_EQ(test::differingBits(*plain.grid, *avx2.grid), 0u);
        EXPECT_GT(test::differingVoxels(*plain.grid, *input), n / 2) << "the refit moved phi";
        // the interface voxels (|phi| < dx) are the ones counted
        std::size_t interface = 0;
        for (std::size_t i = 0; i < reference.flat.size(); ++i) interface += std::abs(reference.flat.phi[i]) < reference.dx;
        EXPECT_EQ(total.count, interface);
        // odd splits: 1, 2047, a third, inside rows
        const std::vector<ChangeSums> ss = refitOn(flowKernels(simd::active()), split, o, aniso, {0, 1, 2047, n / 3, n / 3 + 3, n});
        ChangeSums splitTotal;
        for (const ChangeSums& s : ss) {
            splitTotal.count += s.count;
            splitTotal.maxAbs = std::max(splitTotal.maxAbs, s.maxAbs);
        }
        EXPECT_EQ(splitTotal.count, total.count);
        EXPECT_EQ(splitTotal.maxAbs, total.maxAbs);
        EXPECT_TRUE(sameBits(split.flat.phi.data(), plain.flat.phi.data(), plain.flat.size()));
    }
}
