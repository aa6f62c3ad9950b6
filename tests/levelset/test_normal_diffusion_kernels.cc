// SPDX-License-Identifier: Apache-2.0
/// The normal-map flow's kernels one by one (levelset/normal_diffusion_kernels.h) on the
/// band's rows (levelset/band_layout.h): the rows' layout, analytic answers on a sphere and on
/// constant fields, and each kernel's plain and AVX2 instantiations bit for bit on the same
/// inputs, including the voxels next to the band's and the inner band's edges.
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

/// A level set with the flow's band (half-width 4), its rows, phi on them, the inner band,
/// and the index coordinates of every row's lane 0 (walking the leaves as the rows do).
struct Band {
    openvdb::FloatGrid::Ptr grid;
    BandRows rows;
    BigVector<float> phi;
    InnerBand inner;
    std::vector<openvdb::Coord> origin;
    double dx = 0.0;
    explicit Band(openvdb::FloatGrid::Ptr g) : grid(std::move(g)), dx(grid->voxelSize()[0]) {
        rows.build(*grid, true);
        phi.resize(n8());
        rows.load(phi.data(), true);
        inner.select(rows, phi.data(), 3.5f * float(dx), true);
        origin.assign(1, openvdb::Coord(0));
        for (auto leaf = grid->tree().cbeginLeaf(); leaf; ++leaf) {
            for (int r = 0; r < 64; ++r) {
                for (int z = 0; z < 8; ++z) {
                    if (leaf->isValueOn(openvdb::Index(8 * r + z))) {
                        origin.push_back(leaf->origin().offsetBy(r / 8, r % 8, 0));
                        break;
                    }
                }
            }
        }
    }
    std::size_t n8() const { return 8 * rows.rows(); }
    bool isInner(std::size_t r, int z) const { return (inner.lanes[r] >> z) & 1u; }
    bool isActive(std::size_t r, int z) const { return (rows.active[r] >> z) & 1u; }
    float value(std::size_t r, int z) const { return phi[8 * r + std::size_t(z)]; }
};

openvdb::FloatGrid::Ptr scene(const std::string& spec, float steepness = 1.f, int halfWidth = 4) {
    openvdb::FloatGrid::Ptr g = makeScene(spec);
    resizeBand(*g, halfWidth);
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
/// The lanes of the inner rows that are not inner voxels hold +0 in `f` (a kernel's promise).
std::size_t nonzeroOutsideLanes(const Band& band, const float* f, bool inner = true) {
    std::size_t bad = 0;
    for (std::size_t r = 1; r < band.rows.rows(); ++r) {
        if (inner && !band.inner.lanes[r]) continue;
        for (int z = 0; z < 8; ++z) {
            std::uint32_t bits;
            std::memcpy(&bits, f + 8 * r + std::size_t(z), sizeof bits);
            const bool in = inner ? band.isInner(r, z) : band.isActive(r, z);
            bad += !in && bits != 0u;
        }
    }
    return bad;
}

/// Every output of the flow's field kernels for one instantiation, from the same inputs.
struct Outputs {
    NormalField n0, grad, diffused, diffusedG;
    BigVector<float> normGrad, g, div, kappa, weights, weightsG;
};
Outputs runKernels(const FlowKernels& k, const Band& band, std::size_t block) {
    const std::size_t n8 = band.n8(), rows = band.rows.rows(), entries = band.inner.rows.size();
    Outputs o;
    for (NormalField* f : {&o.n0, &o.grad, &o.diffused, &o.diffusedG}) f->resize(n8);
    for (BigVector<float>* f : {&o.normGrad, &o.g, &o.div, &o.kappa}) f->resize(n8);
    o.weights.resize(4 * n8);
    o.weightsG.resize(4 * n8);
    // in blocks of `block` rows, as the flow splits them across threads
    auto blocks = [&](std::size_t n, const auto& body) {
        for (std::size_t b = 0; b < n; b += block) body(b, std::min(n, b + block));
    };
    const BandRows& br = band.rows;
    const InnerBand& in = band.inner;
    const float invDx = float(1.0 / band.dx), limit = float(1.5 * band.dx);
    const NormalsOut out{&o.n0, o.normGrad.data(), &o.grad};
    blocks(rows, [&](std::size_t b, std::size_t e) {
        k.normals(br, band.phi.data(), 1.0 / band.dx, out, b, e);
    });
    blocks(entries, [&](std::size_t b, std::size_t e) {
        k.conductance(br, in, o.n0, 50.f, o.g.data(), b, e);
    });
    blocks(entries, [&](std::size_t b, std::size_t e) {
        k.divergence(br, in, o.n0, invDx, o.div.data(), b, e);
    });
    blocks(rows, [&](std::size_t b, std::size_t e) {
        k.weights(br, in, nullptr, o.weights.data(), b, e);
    });
    blocks(rows, [&](std::size_t b, std::size_t e) {
        k.weights(br, in, o.g.data(), o.weightsG.data(), b, e);
    });
    blocks(entries, [&](std::size_t b, std::size_t e) {
        k.diffuse(br, in, o.weights.data(), o.n0, o.diffused, b, e);
    });
    blocks(entries, [&](std::size_t b, std::size_t e) {
        k.diffuse(br, in, o.weightsG.data(), o.n0, o.diffusedG, b, e);
    });
    blocks(entries, [&](std::size_t b, std::size_t e) {
        k.compactCurvature(br, in, band.phi.data(), o.grad, limit, invDx, o.kappa.data(), b, e);
    });
    return o;
}

/// Inner voxels within 1.5 voxels of the interface with a face neighbour that is not an inner
/// voxel, and those with one that is not in the band, counted through the grid.
void nearTheEdges(const Band& band, std::size_t& innerEdge, std::size_t& bandEdge) {
    const float inner = 3.5f * float(band.dx), near = 1.5f * float(band.dx);
    auto acc = band.grid->getConstAccessor();
    innerEdge = bandEdge = 0;
    for (auto it = band.grid->cbeginValueOn(); it; ++it) {
        if (!(std::abs(*it) < near)) continue;
        bool notInner = false, notActive = false;
        for (int a = 0; a < 3; ++a) {
            for (int s : {-1, 1}) {
                openvdb::Coord q = it.getCoord();
                q[a] += s;
                float v;
                const bool on = acc.probeValue(q, v);
                notActive = notActive || !on;
                notInner = notInner || !on || !(std::abs(v) < inner);
            }
        }
        innerEdge += notInner;
        bandEdge += notActive;
    }
}

}  // namespace

TEST(NormalDiffusionKernels, RowsHoldTheBandInLeafOrder) {
    // Every active voxel is in exactly one row, at its lane, with its leaf-buffer value; the
    // neighbour rows are the rows one voxel away; the inner band is |phi| < 3.5 voxels.
    const Band band(scene("torus,voxels=32,noise=0.5,seed=3"));
    const BandRows& rows = band.rows;
    ASSERT_GT(rows.rows(), 1u);
    ASSERT_EQ(band.origin.size(), rows.rows());
    EXPECT_EQ(rows.active[0], 0u);  // the empty row
    auto acc = band.grid->getConstAccessor();
    std::size_t active = 0, inner = 0, edges = 0;
    for (std::size_t r = 1; r < rows.rows(); ++r) {
        ASSERT_NE(rows.active[r], 0u) << r;
        for (int z = 0; z < 8; ++z) {
            const openvdb::Coord ijk = band.origin[r].offsetBy(0, 0, z);
            float v;
            ASSERT_EQ(acc.probeValue(ijk, v), band.isActive(r, z)) << ijk;
            ASSERT_EQ(std::memcmp(&v, &rows.data[r][z], sizeof v), 0) << ijk;
            ASSERT_EQ(std::memcmp(&v, &band.phi[8 * r + std::size_t(z)], sizeof v), 0) << ijk;
            active += band.isActive(r, z);
            if (!band.isActive(r, z)) continue;
            EXPECT_EQ(band.isInner(r, z), std::abs(v) < 3.5f * float(band.dx)) << ijk;
            inner += band.isInner(r, z);
        }
        // -x, +x, -y, +y neighbours: the row one voxel away (or none: row 0)
        for (int k = 0; k < 4; ++k) {
            openvdb::Coord o = band.origin[r];
            o[k / 2] += k % 2 ? 1 : -1;
            const std::size_t q = std::size_t(rows.nb[std::size_t(k)][r]);
            if (q == 0) {
                for (int z = 0; z < 8; ++z) EXPECT_FALSE(acc.isValueOn(o.offsetBy(0, 0, z))) << o;
            } else {
                EXPECT_EQ(band.origin[q], o);
            }
        }
        for (int k = 4; k < 6; ++k) {
            const std::size_t q = std::size_t(rows.nb[std::size_t(k)][r]);
            if (q != 0) {
                EXPECT_EQ(band.origin[q], band.origin[r].offsetBy(0, 0, k == 4 ? -8 : 8));
            }
        }
    }
    for (std::size_t k = 0; k < rows.edgeRows.size(); ++k)
        edges += std::size_t(__builtin_popcount(rows.edge[k]));
    EXPECT_EQ(active, band.grid->activeVoxelCount());
    EXPECT_EQ(inner, band.inner.count);
    // the edge voxels: active, with an inactive face neighbour
    std::size_t expectedEdges = 0;
    for (auto it = band.grid->cbeginValueOn(); it; ++it) {
        bool edge = false;
        for (int a = 0; a < 3; ++a) {
            for (int s : {-1, 1}) {
                openvdb::Coord q = it.getCoord();
                q[a] += s;
                edge = edge || !acc.isValueOn(q);
            }
        }
        expectedEdges += edge;
    }
    EXPECT_GT(edges, 0u);
    EXPECT_EQ(edges, expectedEdges);
    // the list of inner rows, and the inner indices
    std::size_t k = 0;
    for (std::size_t i = 0; i < band.inner.rows.size(); ++i) {
        const std::size_t r = std::size_t(band.inner.rows[i]);
        EXPECT_NE(band.inner.lanes[r], 0u);
        EXPECT_EQ(std::size_t(band.inner.first[i]), k);
        for (int z = 0; z < 8; ++z) {
            if (!band.isInner(r, z)) continue;
            EXPECT_EQ(band.inner.entryOf(k), i);
            ++k;
        }
    }
    EXPECT_EQ(k, inner);
}

TEST(NormalDiffusionKernels, NormalsDivergenceAndCompactCurvatureOfASphere) {
    // On the unit sphere's distance: N0 = x / |x|, |grad phi| = 1, and div N0 and the compact
    // curvature are kappa = 2 / |x| near the interface (to discretisation error).
    const Band band(scene("sphere,voxels=48"));
    for (simd::Isa isa : {simd::Isa::Scalar, simd::cpuBest()}) {
        const Outputs o = runKernels(flowKernels(isa), band, 64);
        std::size_t checked = 0;
        double worstN = 0.0, worstGrad = 0.0, worstDiv = 0.0, worstCompact = 0.0;
        for (std::size_t r = 1; r < band.rows.rows(); ++r) {
            for (int z = 0; z < 8; ++z) {
                const std::size_t s = 8 * r + std::size_t(z);
                if (!band.isInner(r, z)) continue;
                const openvdb::Vec3d n(o.n0.x[s], o.n0.y[s], o.n0.z[s]);
                ASSERT_NEAR(n.length(), 1.0, 1e-6);
                if (!(std::abs(band.value(r, z)) < 0.5 * band.dx)) continue;
                const openvdb::Vec3d x = band.grid->indexToWorld(band.origin[r].offsetBy(0, 0, z));
                const double kappa = 2.0 / x.length();
                worstN = std::max(worstN, 1.0 - n.dot(x / x.length()));
                worstGrad = std::max(worstGrad, std::abs(o.normGrad[s] - 1.0));
                worstDiv = std::max(worstDiv, std::abs(o.div[s] - kappa) / kappa);
                worstCompact = std::max(worstCompact, std::abs(o.kappa[s] - kappa) / kappa);
                ++checked;
            }
        }
        std::printf(
            "[sphere kernels, %s] %zu interface voxels: 1 - N0.x/|x| <= %.2g, "
            "| |grad phi| - 1 | <= %.2g, relative error of div N0 <= %.2g, of kappa_c "
            "<= %.2g\n",
            simd::name(isa), checked, worstN, worstGrad, worstDiv, worstCompact);
        EXPECT_GT(checked, 1000u);
        EXPECT_LT(worstN, 1e-6);
        EXPECT_LT(worstGrad, 0.002);
        EXPECT_LT(worstDiv, 0.005);
        EXPECT_LT(worstCompact, 0.005);
        for (const float* f : {o.n0.x.data(), o.normGrad.data(), o.grad.x.data()}) {
            EXPECT_EQ(nonzeroOutsideLanes(band, f, false), 0u);  // inactive lanes
        }
        for (const float* f : {o.g.data(), o.div.data(), o.kappa.data()}) {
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
            for (int a = 0; a < 3; ++a)
                n[a][8 * r + std::size_t(z)] = band.isActive(r, z) ? c[a] : 0.f;
        }
    }
    const std::size_t entries = band.inner.rows.size();
    for (simd::Isa isa : {simd::Isa::Scalar, simd::cpuBest()}) {
        const FlowKernels& k = flowKernels(isa);
        BigVector<float> g(n8), div(n8), w(4 * n8);
        NormalField out;
        out.resize(n8);
        k.conductance(band.rows, band.inner, n, 50.f, g.data(), 0, entries);
        k.divergence(band.rows, band.inner, n, float(1.0 / band.dx), div.data(), 0, entries);
        k.weights(band.rows, band.inner, g.data(), w.data(), 0, band.rows.rows());
        k.diffuse(band.rows, band.inner, w.data(), n, out, 0, entries);
        for (std::size_t r = 1; r < band.rows.rows(); ++r) {
            for (int z = 0; z < 8; ++z) {
                const std::size_t s = 8 * r + std::size_t(z);
                if (!band.isInner(r, z)) continue;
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
    // csg has voxels near the interface whose face neighbours are outside the inner band; in
    // a band of half-width 2 they are outside the band (the compact curvature then takes the
    // central normal, and the gradient is one-sided).
    if (simd::cpuBest() != simd::Isa::Avx2) GTEST_SKIP() << "no AVX2 on this CPU";
    for (int variant = 0; variant < 3; ++variant) {
        const float steepness = variant == 1 ? 2.5f : 1.f;
        const Band band(scene("csg,voxels=32,noise=0.5,seed=3", steepness, variant == 2 ? 2 : 4));
        std::size_t innerEdge, bandEdge;
        nearTheEdges(band, innerEdge, bandEdge);
        if (variant == 1) {
            EXPECT_GT(innerEdge, 100u);
        }
        if (variant == 2) {
            EXPECT_GT(bandEdge, 100u);
        }
        const Outputs p = runKernels(flowKernels(simd::Isa::Scalar), band, band.rows.rows());
        for (std::size_t block : {band.rows.rows(), std::size_t(5)}) {
            const Outputs a = runKernels(flowKernels(simd::Isa::Avx2), band, block);
            const std::string what =
                "variant " + std::to_string(variant) + " block " + std::to_string(block);
            EXPECT_TRUE(sameBits(p.n0, a.n0)) << what;
            EXPECT_TRUE(sameBits(p.grad, a.grad)) << what;
            EXPECT_TRUE(sameBits(p.normGrad.data(), a.normGrad.data(), band.n8())) << what;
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
/// The refit on `band` (which it modifies: phi on the rows and the grid) with the inputs `o`,
/// over the inner voxels between consecutive `splits`; the sums per range.
std::vector<ChangeSums> refitOn(const FlowKernels& k, Band& band, const Outputs& o, bool aniso,
                                const std::vector<std::size_t>& splits) {
    const RefitArgs args{&band.rows,
                         &band.inner,
                         band.phi.data(),
                         o.div.data(),
                         o.kappa.data(),
                         o.normGrad.data(),
                         aniso ? o.g.data() : nullptr,
                         aniso ? o.kappa.data() : nullptr,
                         band.dx * band.dx / 6.0 * 0.9,
                         band.dx,
                         1.5 * band.dx};
    std::vector<ChangeSums> sums(splits.size() - 1);
    for (std::size_t j = 0; j + 1 < splits.size(); ++j)
        k.refit(args, splits[j], splits[j + 1], sums[j]);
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
    // The refit (phi += dt |grad phi| force on the inner voxels, written to the rows and the
    // leaf buffers, and the change statistics) in both instantiations on copies of one band:
    // the same values and the same sums, block by block. Split at inner indices inside rows,
    // it updates every voxel once (and no other) and counts every interface voxel once.
    const openvdb::FloatGrid::Ptr input = scene("csg,voxels=32,noise=0.5,seed=3");
    const Band reference(input->deepCopy());
    const Outputs o = runKernels(flowKernels(simd::Isa::Scalar), reference, reference.rows.rows());
    const std::size_t n = reference.inner.count;
    ASSERT_GT(n, 3 * kBlock);
    std::size_t interface = 0;  // the voxels whose change is counted: |phi| < dx
    for (auto it = input->cbeginValueOn(); it; ++it) interface += std::abs(*it) < reference.dx;
    for (bool aniso : {false, true}) {
        Band plain(input->deepCopy()), avx2(input->deepCopy()), split(input->deepCopy());
        const std::vector<ChangeSums> sp =
            refitOn(flowKernels(simd::Isa::Scalar), plain, o, aniso, blocksOf(n, kBlock));
        const std::vector<ChangeSums> sa =
            refitOn(flowKernels(simd::cpuBest()), avx2, o, aniso, blocksOf(n, kBlock));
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
        EXPECT_TRUE(sameBits(plain.phi.data(), avx2.phi.data(), plain.n8()));
        EXPECT_EQ(test::differingBits(*plain.grid, *avx2.grid), 0u);
        EXPECT_EQ(total.count, interface);
        // every inner voxel moved, no other voxel did (active or not), and the rows say so
        std::size_t moved = 0, strays = 0;
        for (std::size_t r = 1; r < plain.rows.rows(); ++r) {
            for (int z = 0; z < 8; ++z) {
                const float was = reference.value(r, z), now = plain.value(r, z);
                const bool differ = std::memcmp(&was, &now, sizeof was) != 0;
                moved += differ && plain.isInner(r, z);
                strays += differ && !plain.isInner(r, z);
                EXPECT_EQ(std::memcmp(&now, &plain.rows.data[r][z], sizeof now), 0);
            }
        }
        EXPECT_GT(moved, n / 2);
        EXPECT_EQ(strays, 0u);
        // odd splits: 1, 2047, a third, inside rows
        const std::vector<ChangeSums> ss = refitOn(flowKernels(simd::active()), split, o, aniso,
                                                   {0, 1, 2047, n / 3, n / 3 + 3, n});
        ChangeSums splitTotal;
        for (const ChangeSums& s : ss) {
            splitTotal.count += s.count;
            splitTotal.maxAbs = std::max(splitTotal.maxAbs, s.maxAbs);
        }
        EXPECT_EQ(splitTotal.count, total.count);
        EXPECT_EQ(splitTotal.maxAbs, total.maxAbs);
        EXPECT_TRUE(sameBits(split.phi.data(), plain.phi.data(), plain.n8()));
        EXPECT_EQ(test::differingBits(*split.grid, *plain.grid), 0u);
    }
}
