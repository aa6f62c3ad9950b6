// SPDX-License-Identifier: Apache-2.0
/// Total-curvature flow by the normal-map method (Tasdizen, Whitaker, Burchard & Osher 2002;
/// DESIGN.md "Level-set smoothing", steps 1-4):
///   1. N0 = grad phi / |grad phi| on the inner band (interface voxels and neighbours);
///   2. diffuse N on the surface, dN/dt = div(g grad N), keeping |N| = 1. Because phi is a
///      signed distance, N is constant along the normal, so the 3D Laplacian of N equals its
///      surface Laplacian at the interface: a 7-point scheme on the band is the surface
///      diffusion (Neumann at the inner band's edge, consistent with that). Isotropic: g = 1.
///      Anisotropic: g = exp(-(|grad Nr| dx)^2 / (2 mu^2)) on a regularised copy Nr of N0
///      (a few isotropic sub-steps first, Catte et al.), so the conductance sees creases
///      rather than the noise;
///   3. refit phi: dphi/dt = |grad phi| (kappa - div N), with kappa = div N0 by the same
///      central differences as div N: wherever the processing left the normals alone (a clean
///      sphere, a kept crease) the force is exactly zero. "aniso" adds an odd-even damping
///      term g (kappa_c - div N0) within 1.5 voxels of the interface (compactCurvature);
///   4. the base class renormalises phi (LevelSetTracker) after every
///      EvolverParams::renormEvery-th iteration, and sooner when the interface has moved
///      towards the band's edge (renormalizationDue()). Only then is the band rebuilt
///      around the interface (dilate, trim); otherwise it is renormalised in place. With
///      normalEvery > 1 a step that processes the normals rebuilds the band before it when
///      the edge is already within a quarter voxel of the trigger (rebuildBeforeAdvance()):
///      a rebuild soon after would otherwise force a second processing.
///
/// Data layout. Every step works on flat arrays, not on the tree:
/// - FlatBand: all active voxels in leaf order, their six face neighbours and their address
///   in the leaf buffers. Built once per band topology, i.e. after each renormalisation.
/// - InnerBand: the voxels with |phi| < 3.5 voxels, re-selected from phi every iteration,
///   with neighbour indices into itself.
/// A missing neighbour is stored as the voxel's own index, so the sums need no branches: a
/// difference with oneself is zero (no flux), and a one-sided difference is the central
/// formula with weight 1 instead of 1/2.
/// The step is a function of phi alone (which voxels are active, and their values), so a
/// run resumed from a snapshot continues exactly as the uninterrupted run.
#include <openvdb/tree/LeafManager.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include "curvature/util/big_buffer.h"
#include "curvature/util/cpu.h"
#include "curvature/util/math.h"
#include "levelset/band_update.h"
#include "levelset/flows.h"
#include "levelset/narrow_band.h"

#if CURVFLOW_X86
#include <immintrin.h>
#endif

namespace curvflow::levelset::detail {

namespace {
using openvdb::Coord;
using openvdb::Vec3f;
using Neighbours = std::array<std::int32_t, 6>;  ///< -x, +x, -y, +y, -z, +z

/// Explicit normal-diffusion sub-step in index units: dt = 1/8 voxel^2 < 1/6 (stability).
constexpr float kNormalDt = 0.125f;
/// Inner band (voxels) on which the normals are diffused: |phi| < 3.5. Its edge is a
/// one-sided (zero-flux along the grid axis) boundary, which is wrong for normals that are
/// not axis-aligned; the error diffuses inward by about 1.6 voxels per iteration (10 sub-steps
/// of dx^2/8). With the edge at 2.5 voxels it reached the interface: a clean sphere of radius
/// 16 voxels shrank by 0.009 voxel and roughened to 0.009 voxel RMS in 200 iterations, and a
/// noisy one stalled at 6.6x less error; at 3.5 voxels drift and roughness are 0.0008 and
/// 0.0024 voxel and the noisy sphere keeps improving (10x at 400 iterations). Costs a band of
/// half-width 4 instead of 3.
constexpr float kInnerBand = 3.5f;
/// The band is rebuilt early when a voxel on its edge (one with an inactive neighbour) is
/// nearer the interface than halfWidth - kEdgeMargin voxels: after a renormalisation edge
/// voxels sit at halfWidth - 1 or further, so the interface has moved half a voxel towards
/// the edge since.
constexpr float kEdgeMargin = 1.5f;
/// A step that processes the normals rebuilds the band first when an edge voxel is nearer the
/// interface than halfWidth - kProcessEdgeMargin voxels (a quarter voxel short of where a
/// rebuild puts the edge), so that the processed target is not thrown away by a rebuild a
/// few iterations later: see rebuildBeforeAdvance().
constexpr float kProcessEdgeMargin = 1.25f;

/// "aniso" adds g (kappa_c - div N0) to the refit force where |phi| < kRippleBand voxels
/// (see compactCurvature). Farther out the term fought the tracker: with renormalisation every
/// 4th step the energy then jumped by 0.04-0.3 % at each renormalisation; within 1.5 voxels
/// it is monotone.
constexpr double kRippleBand = 1.5;

/// The block size of forEachBlock (fixed: per-block partial sums are thread-count independent).
constexpr std::size_t kBlock = 2048;

/// Run body(begin, end) over blocks of [0, n): [k kBlock, (k + 1) kBlock).
template <class BodyT>
void forEachBlock(std::size_t n, bool threaded, const BodyT& body) {
    forEachLeaf((n + kBlock - 1) / kBlock, threaded, [&](std::size_t k) {
        body(k * kBlock, std::min(n, (k + 1) * kBlock));
    });
}

/// Every active voxel of phi, flattened in leaf order.
struct FlatBand {
    BigVector<Neighbours> nb;       ///< face neighbours, own index where inactive
    BigVector<float*> value;        ///< where the voxel's value lives in its leaf buffer
    BigVector<std::int32_t> edge;   ///< voxels with at least one inactive neighbour
    BigVector<float> phi;           ///< the values, loaded at each step
    BigVector<std::int32_t> leafFirst;  ///< index of each leaf's first active voxel
    BigVector<std::uint32_t> slot;  ///< leaf number * 512 + offset in the leaf, per voxel
    BigVector<std::array<std::int32_t, 6>> leafFace;  ///< face-neighbour leaves, -1: none
    std::size_t leafCount = 0;
    openvdb::Index64 activeVoxels = 0;

    std::size_t size() const { return nb.size(); }
    bool matches(const openvdb::FloatGrid& grid) const {
        return !nb.empty() && grid.tree().leafCount() == leafCount &&
               grid.tree().activeVoxelCount() == activeVoxels;
    }

    void build(openvdb::FloatGrid& grid, bool threaded) {
        using Leaf = openvdb::FloatTree::LeafNodeType;
        constexpr int kDim = int(Leaf::DIM);
        openvdb::tree::LeafManager<openvdb::FloatTree> leafs(grid.tree());
        const std::size_t nLeafs = leafs.leafCount();
        // A voxel's index: its leaf's first index plus the active voxels before it in the
        // leaf, counted row by row (a row is the 8 voxels along z at one x, y: one byte of the
        // value mask). No index tree is allocated (on this VM a page fault costs ~12 us, so a
        // tree the size of the band costs more than the whole build).
        struct LeafInfo {
            std::int32_t first;
            std::int32_t rowStart[64];  // active voxels of the leaf before row x * 8 + y
            std::uint8_t rowBits[64];   // bit z: voxel (x, y, z) is active
            std::int32_t face[6];       // leaf numbers of the face neighbours, -1 where none
        };
        BigVector<LeafInfo> info(nLeafs);
        std::int32_t count = 0;
        for (std::size_t n = 0; n < nLeafs; ++n) {
            const auto& mask = leafs.leaf(n).getValueMask();
            LeafInfo& l = info[n];
            l.first = count;
            std::int32_t c = 0;
            for (int r = 0; r < 64; ++r) {
                const unsigned bits =
                    unsigned(mask.template getWord<std::uint64_t>(openvdb::Index(r >> 3)) >> (8 * (r & 7))) & 0xffu;
                l.rowBits[r] = std::uint8_t(bits);
                l.rowStart[r] = c;
                c += popcount64(bits);
            }
            count += c;
        }
        {
            // Leaf numbers by origin: a sorted list (thousands of leaves, six lookups each).
            BigVector<std::pair<Coord, std::int32_t>> byOrigin(nLeafs);
            for (std::size_t n = 0; n < nLeafs; ++n) {
                byOrigin[n] = {leafs.leaf(n).origin(), std::int32_t(n)};
            }
            auto less = [](const std::pair<Coord, std::int32_t>& a,
                           const std::pair<Coord, std::int32_t>& b) { return a.first < b.first; };
            std::sort(byOrigin.begin(), byOrigin.end(), less);
            forEachLeaf(nLeafs, threaded, [&](std::size_t n) {
                for (int a = 0; a < 3; ++a) {
                    for (int s = 0; s < 2; ++s) {
                        Coord o = leafs.leaf(n).origin();
                        o[a] += s ? kDim : -kDim;
                        const auto it = std::lower_bound(byOrigin.begin(), byOrigin.end(),
                                                         std::make_pair(o, 0), less);
                        info[n].face[2 * a + s] =
                            it != byOrigin.end() && it->first == o ? it->second : -1;
                    }
                }
            });
        }
        leafFirst.resize(nLeafs);
        leafFace.resize(nLeafs);
        for (std::size_t n = 0; n < nLeafs; ++n) {
            leafFirst[n] = info[n].first;
            std::copy(std::begin(info[n].face), std::end(info[n].face), leafFace[n].begin());
        }
        slot.resize(std::size_t(count));
        nb.resize(std::size_t(count));
        value.resize(std::size_t(count));
        phi.resize(std::size_t(count));
        leafCount = grid.tree().leafCount();
        activeVoxels = grid.tree().activeVoxelCount();
        static_assert(kDim == 8, "rows of 8 voxels: one byte of the value mask");
        // rank[bits][z]: the set bits of `bits` below bit z (a row's voxels before voxel z)
        static const std::array<std::array<std::uint8_t, 8>, 256> rank = [] {
            std::array<std::array<std::uint8_t, 8>, 256> t{};
            for (unsigned bits = 0; bits < 256; ++bits) {
                for (unsigned z = 0; z < 8; ++z) {
                    t[bits][z] = std::uint8_t(popcount64(bits & ((1u << z) - 1u)));
                }
            }
            return t;
        }();
        // A neighbour row: its active bits and the index of its first active voxel (the
        // row of an absent leaf has no bits).
        struct Row {
            unsigned bits = 0;
            std::int32_t first = 0;
        };
        auto rowOf = [&](std::int32_t leaf, int r) {
            Row row;
            if (leaf >= 0) {
                const LeafInfo& l = info[std::size_t(leaf)];
                row.bits = l.rowBits[r];
                row.first = l.first + l.rowStart[r];
            }
            return row;
        };
        BigVector<std::uint8_t> onEdge(static_cast<std::size_t>(count));
        forEachLeaf(nLeafs, threaded, [&](std::size_t n) {
            Leaf& leaf = leafs.leaf(n);
            const LeafInfo& l = info[n];
            const std::int32_t self = std::int32_t(n);
            float* data = leaf.buffer().data();
            for (int r = 0; r < 64; ++r) {
                const unsigned bits = l.rowBits[r];
                if (!bits) continue;
                const int x = r >> 3, y = r & 7;
                // -x, +x, -y, +y rows (same z lanes); across a leaf face, the neighbour leaf's
                // far side. -z, +z: the row continues into the leaves below and above.
                const Row side[4] = {
                    x > 0 ? rowOf(self, r - 8) : rowOf(l.face[0], 56 + y),
                    x < 7 ? rowOf(self, r + 8) : rowOf(l.face[1], y),
                    y > 0 ? rowOf(self, r - 1) : rowOf(l.face[2], 8 * x + 7),
                    y < 7 ? rowOf(self, r + 1) : rowOf(l.face[3], 8 * x)};
                const Row below = rowOf(l.face[4], r), above = rowOf(l.face[5], r);
                // z - 1 and z + 1 active, lane by lane (lane 0 from below, lane 7 from above)
                const unsigned down = ((bits << 1) | (below.bits >> 7)) & 0xffu;
                const unsigned up = (bits >> 1) | ((above.bits & 1u) << 7);
                const unsigned inner =
                    side[0].bits & side[1].bits & side[2].bits & side[3].bits & down & up;
                const std::int32_t belowTop = below.first + rank[below.bits][7];
                const std::int32_t aboveBottom = above.first;
                std::int32_t i = l.first + l.rowStart[r];
                for (unsigned rest = bits; rest; rest &= rest - 1, ++i) {
                    const int z = __builtin_ctz(rest);
                    const openvdb::Index pos = openvdb::Index(8 * r + z);
                    value[std::size_t(i)] = data + pos;
                    slot[std::size_t(i)] = std::uint32_t(n) * Leaf::SIZE + pos;
                    Neighbours& out = nb[std::size_t(i)];
                    for (int f = 0; f < 4; ++f) {
                        const Row& q = side[f];
                        out[std::size_t(f)] = (q.bits >> z) & 1u ? q.first + rank[q.bits][z] : i;
                    }
                    out[4] = (down >> z) & 1u ? (z > 0 ? i - 1 : belowTop) : i;
                    out[5] = (up >> z) & 1u ? (z < 7 ? i + 1 : aboveBottom) : i;
                    onEdge[std::size_t(i)] = std::uint8_t(((inner >> z) & 1u) ^ 1u);
                }
            }
        });
        edge.resize(std::size_t(count));
        std::size_t edges = 0;
        for (std::size_t i = 0; i < std::size_t(count); ++i) {  // branch-free compaction
            edge[edges] = std::int32_t(i);
            edges += onEdge[i];
        }
        edge.resize(edges);
    }

    void load(bool threaded) {
        forEachBlock(size(), threaded, [&](std::size_t b, std::size_t e) {
            for (std::size_t i = b; i < e; ++i) phi[i] = *value[i];
        });
    }

    /// Gradient of phi (index units) at voxel i.
    openvdb::Vec3d gradient(std::int32_t i) const {
        const Neighbours& v = nb[std::size_t(i)];
        openvdb::Vec3d g;
        for (int a = 0; a < 3; ++a) {
            const std::int32_t m = v[std::size_t(2 * a)], p = v[std::size_t(2 * a + 1)];
            const double d = double(phi[std::size_t(p)]) - double(phi[std::size_t(m)]);
            // halved where both neighbours exist; a select, not a branch (x 1.0 is exact)
            g[a] = ((m != i) & (p != i) ? 0.5 : 1.0) * d;
        }
        return g;
    }
};

/// The inner band |phi| < kInnerBand voxels as indices into the FlatBand, in its order, with
/// neighbour indices into itself (own index where the neighbour is not in the inner band),
/// one array per face (-x, +x, -y, +y, -z, +z) so that eight voxels' neighbours load at once.
struct InnerBand {
    BigVector<std::int32_t> full;
    std::array<BigVector<std::int32_t>, 6> nb;
    BigVector<std::int32_t> innerOf;  // scratch: FlatBand index -> inner index or -1

    std::size_t size() const { return full.size(); }

    /// `neighbours` false: nb is left empty (the row pipeline does not read it).
    void select(const FlatBand& band, float limit, bool threaded, bool neighbours = true) {
        innerOf.resize(band.size());
        full.resize(band.size());
        std::size_t count = 0;
        for (std::size_t i = 0; i < band.size(); ++i) {  // branch-free: the selection is ~half
            const bool in = std::abs(band.phi[i]) < limit;
            full[count] = std::int32_t(i);
            innerOf[i] = in ? std::int32_t(count) : -1;
            count += in;
        }
        full.resize(count);
        if (!neighbours) {
            for (auto& face : nb) face.clear();
            return;
        }
        for (auto& face : nb) face.resize(full.size());
        forEachBlock(full.size(), threaded, [&](std::size_t b, std::size_t e) {
            for (std::size_t k = b; k < e; ++k) {
                const Neighbours& v = band.nb[std::size_t(full[k])];
                for (std::size_t f = 0; f < 6; ++f) {
                    const std::int32_t j = innerOf[std::size_t(v[f])];
                    nb[f][k] = j >= 0 ? j : std::int32_t(k);
                }
            }
        });
    }

    /// Difference of f along axis a at inner voxel i (index units): central, one-sided where
    /// one neighbour is missing, 0 where both are.
    float axisDiff(const float* f, std::size_t i, int a) const {
        const std::int32_t m = nb[std::size_t(2 * a)][i], p = nb[std::size_t(2 * a + 1)][i];
        const float d = f[p] - f[m];
        return (m != std::int32_t(i) && p != std::int32_t(i)) ? d * 0.5f : d;
    }
};

/// The inner band as rows of eight voxels along z (one leaf, one x, one y; the leaf offset
/// is x * 64 + y * 8 + z), so that the diffusion loads a row's neighbours as whole vectors
/// instead of gathering them voxel by voxel. Every row holding an inner voxel, in the inner
/// band's order: a row's inner voxels are consecutive there, in lane order. Row 0 is an empty
/// row (no lanes, zero values): the neighbour of every row whose neighbour holds no inner voxel.
struct InnerRows {
    BigVector<std::uint8_t> lanes;  ///< bit z: lane z is an inner voxel
    BigVector<std::int32_t> first;  ///< inner index of the row's first inner voxel
    BigVector<std::int32_t> slot;   ///< per inner voxel: its place in row layout, 8 row + z
    /// rows holding the -x, +x, -y, +y neighbours (same lanes) and the -z, +z rows (the
    /// rows continuing this one into the leaves below and above in z)
    std::array<BigVector<std::int32_t>, 6> nb;
    /// scratch: leaf * 64 + x * 8 + y -> row, 0: none (all 0 between builds: only the keys
    /// of the rows are set, and reset at the end, so no band-sized clear per step)
    BigVector<std::int32_t> rowOfKey;

    std::size_t rows() const { return lanes.size(); }

    void build(const FlatBand& band, const InnerBand& inner, bool threaded) {
        lanes.assign(1, 0);
        first.assign(1, 0);
        slot.resize(inner.size());
        if (rowOfKey.size() != band.leafFace.size() * 64) rowOfKey.assign(band.leafFace.size() * 64, 0);
        std::uint32_t lastKey = ~0u;
        for (std::size_t k = 0; k < inner.size(); ++k) {
            const std::uint32_t s = band.slot[std::size_t(inner.full[k])];
            const std::uint32_t key = s >> 3;
            if (key != lastKey) {
                rowOfKey[key] = std::int32_t(lanes.size());
                lanes.push_back(0);
                first.push_back(std::int32_t(k));
                lastKey = key;
            }
            lanes.back() = std::uint8_t(lanes.back() | (1u << (s & 7)));
            slot[k] = std::int32_t(8 * (lanes.size() - 1) + (s & 7));
        }
        for (auto& face : nb) face.assign(lanes.size(), 0);
        // Keys of rows: leaf n, x, y. Neighbours within the leaf, else in the face leaf.
        forEachBlock(lanes.size() - 1, threaded, [&](std::size_t b, std::size_t e) {
            for (std::size_t r = b + 1; r < e + 1; ++r) {
                const std::uint32_t s = band.slot[std::size_t(inner.full[std::size_t(first[r])])];
                const std::uint32_t key = s >> 3, n = key >> 6;
                const int x = int((key >> 3) & 7), y = int(key & 7);
                const auto& face = band.leafFace[n];
                auto at = [&](std::int32_t leaf, int xx, int yy) -> std::int32_t {
                    return leaf < 0 ? 0 : rowOfKey[std::uint32_t(leaf) * 64 + std::uint32_t(xx * 8 + yy)];
                };
                const std::int32_t self = std::int32_t(n);
                nb[0][r] = x > 0 ? at(self, x - 1, y) : at(face[0], 7, y);
                nb[1][r] = x < 7 ? at(self, x + 1, y) : at(face[1], 0, y);
                nb[2][r] = y > 0 ? at(self, x, y - 1) : at(face[2], x, 7);
                nb[3][r] = y < 7 ? at(self, x, y + 1) : at(face[3], x, 0);
                nb[4][r] = at(face[4], x, y);
                nb[5][r] = at(face[5], x, y);
            }
        });
        for (std::size_t r = 1; r < lanes.size(); ++r) {
            rowOfKey[band.slot[std::size_t(inner.full[std::size_t(first[r])])] >> 3] = 0;
        }
    }
};

/// A unit normal per inner-band voxel, one array per component (the sweeps below gather
/// six neighbours per voxel; three float arrays keep each gather to one cache line).
struct NormalField {
    BigVector<float> x, y, z;
    void resize(std::size_t n) {
        x.resize(n);
        y.resize(n);
        z.resize(n);
    }
    std::size_t size() const { return x.size(); }
    const BigVector<float>& operator[](int a) const { return a == 0 ? x : a == 1 ? y : z; }
};

/// Where computeNormals also puts each inner voxel's gradient (as floats) and phi, in row
/// layout (InnerRows::slot): compactCurvature's row kernel reads them there.
struct RowCopy {
    const std::int32_t* slot;
    NormalField* grad;
    float* phi;
};

/// computeNormals for the inner voxels [b, e), one at a time.
void computeNormalsScalar(const FlatBand& band, const InnerBand& inner, double invDx,
                          NormalField& normals, float* normGrad, const RowCopy* rc,
                          std::size_t b, std::size_t e) {
    for (std::size_t k = b; k < e; ++k) {
        const openvdb::Vec3d g = band.gradient(inner.full[k]);
        if (rc) {
            const std::size_t s = std::size_t(rc->slot[k]);
            rc->grad->x[s] = float(g[0]);
            rc->grad->y[s] = float(g[1]);
            rc->grad->z[s] = float(g[2]);
            rc->phi[s] = band.phi[std::size_t(inner.full[k])];
        }
        const double len = g.length();
        const bool ok = len > 0.0 && std::isfinite(len);
        // one division, three products (computeNormalsAvx2: the same)
        const double inv = 1.0 / len;
        const Vec3f n = ok ? Vec3f(g * inv) : Vec3f(0.f);
        normals.x[k] = n[0];
        normals.y[k] = n[1];
        normals.z[k] = n[2];
        normGrad[k] = ok ? float(len * invDx) : 0.f;
    }
}

#if CURVFLOW_X86
/// The gradients (index units) of phi at the FlatBand voxels idx[0..3], as FlatBand::gradient
/// computes them, one vector per axis.
__attribute__((target("avx2"))) inline void gradient4(const FlatBand& band,
                                                      const std::int32_t (&idx)[4],
                                                      __m256d (&g)[3]) {
    // From registers, not through memory (a wide load of four narrow stores stalls).
    const openvdb::Vec3d g0 = band.gradient(idx[0]), g1 = band.gradient(idx[1]),
                         g2 = band.gradient(idx[2]), g3 = band.gradient(idx[3]);
    for (int a = 0; a < 3; ++a) g[a] = _mm256_setr_pd(g0[a], g1[a], g2[a], g3[a]);
}

/// |g| of four gradients: sqrt((x*x + y*y) + z*z), Vec3d::length's order.
__attribute__((target("avx2"))) inline __m256d length4(const __m256d (&g)[3]) {
    return _mm256_sqrt_pd(_mm256_add_pd(
        _mm256_add_pd(_mm256_mul_pd(g[0], g[0]), _mm256_mul_pd(g[1], g[1])),
        _mm256_mul_pd(g[2], g[2])));
}

/// computeNormalsScalar four voxels at a time, for [b, e) with e - b a multiple of 4: the
/// neighbours' differences voxel by voxel, the square roots and divisions in AVX2 vectors of
/// doubles. The same double operations in the same order and no FMA, so the same bits
/// (tested). It calls no non-AVX code: GCC then tail-calls without a vzeroupper, and every
/// SSE instruction after it pays for the dirty upper halves (a 20 % slower step, measured).
__attribute__((target("avx2"))) void computeNormalsAvx2(const FlatBand& band,
                                                        const InnerBand& inner, double invDx,
                                                        NormalField& normals, float* normGrad,
                                                        const RowCopy* rc, std::size_t b,
                                                        std::size_t e) {
    const __m256d zero = _mm256_setzero_pd(), inf = _mm256_set1_pd(HUGE_VAL),
                  scale = _mm256_set1_pd(invDx);
    std::size_t k = b;
    for (; k + 4 <= e; k += 4) {
        const std::int32_t idx[4] = {inner.full[k], inner.full[k + 1], inner.full[k + 2],
                                     inner.full[k + 3]};
        __m256d g[3];
        gradient4(band, idx, g);
        if (rc) {
            alignas(16) float gf[3][4];
            for (int a = 0; a < 3; ++a) _mm_store_ps(gf[a], _mm256_cvtpd_ps(g[a]));
            float* to[3] = {rc->grad->x.data(), rc->grad->y.data(), rc->grad->z.data()};
            for (int l = 0; l < 4; ++l) {
                const std::size_t s = std::size_t(rc->slot[k + std::size_t(l)]);
                for (int a = 0; a < 3; ++a) to[a][s] = gf[a][l];
                rc->phi[s] = band.phi[std::size_t(idx[l])];
            }
        }
        const __m256d len = length4(g);
        const __m256d ok = _mm256_and_pd(_mm256_cmp_pd(len, zero, _CMP_GT_OQ),
                                         _mm256_cmp_pd(len, inf, _CMP_LT_OQ));
        float* out[3] = {normals.x.data(), normals.y.data(), normals.z.data()};
        // 1/|g| once: the divider is the bottleneck here (three divisions took a third of it)
        const __m256d inv = _mm256_div_pd(_mm256_set1_pd(1.0), len);
        for (int a = 0; a < 3; ++a) {
            _mm_storeu_ps(out[a] + k, _mm256_cvtpd_ps(_mm256_and_pd(_mm256_mul_pd(g[a], inv), ok)));
        }
        _mm_storeu_ps(normGrad + k, _mm256_cvtpd_ps(_mm256_and_pd(_mm256_mul_pd(len, scale), ok)));
    }
}
#endif

/// N0 = grad phi / |grad phi|, and |grad phi| (world units), on the inner band.
/// `rc` (if not null) gets the gradients and phi in row layout too.
void computeNormals(const FlatBand& band, const InnerBand& inner, double dx, bool threaded,
                    bool vectorized, NormalField& normals, BigVector<float>& normGrad,
                    const RowCopy* rc = nullptr) {
    normals.resize(inner.size());
    normGrad.resize(inner.size());
    const double invDx = 1.0 / dx;
    forEachBlock(inner.size(), threaded, [&](std::size_t b, std::size_t e) {
#if CURVFLOW_X86
        if (vectorized) {
            const std::size_t e4 = b + (e - b) / 4 * 4;
            computeNormalsAvx2(band, inner, invDx, normals, normGrad.data(), rc, b, e4);
            b = e4;  // the last voxels one at a time
        }
#endif
        (void)vectorized;
        computeNormalsScalar(band, inner, invDx, normals, normGrad.data(), rc, b, e);
    });
}

/// e^x for the conductance (x <= 0), in floats, by Cephes' expf: n = round(x log2 e),
/// r = (x - n C1) - n C2 (C1 + C2 = ln 2), e^r by its degree-7 polynomial, times 2^n; 0 below
/// -87.33654 (where 2^n would leave the normal floats). Within a few ulp of std::exp, and
/// one formula for the scalar and the AVX2 path (expNonPositiveAvx2: the same bits), instead
/// of std::exp lane by lane (a third of the conductance pass).
constexpr float kExpLow = -87.33654f, kLog2e = 1.44269504088896341f, kExpC1 = 0.693359375f,
                kExpC2 = -2.12194440e-4f;
constexpr float kExpP[6] = {1.9875691500e-4f, 1.3981999507e-3f, 8.3334519073e-3f,
                            4.1665795894e-2f, 1.6666665459e-1f, 5.0000001201e-1f};
inline float expNonPositive(float x) {
    const bool under = !(x >= kExpLow);
    const float xc = under ? kExpLow : x;
    const float n = std::nearbyint(xc * kLog2e);
    const float r = (xc - n * kExpC1) - n * kExpC2;
    float p = kExpP[0];
    for (int i = 1; i < 6; ++i) p = p * r + kExpP[i];
    const float y = (p * (r * r) + r) + 1.f;
    const std::uint32_t bits = std::uint32_t(std::int32_t(n) + 127) << 23;
    float scale;
    std::memcpy(&scale, &bits, sizeof scale);
    return under ? 0.f : y * scale;
}

/// The weights of one explicit sub-step at a voxel from its six face conductances g_f
/// (-x .. +z; +0 across a face whose neighbour is not an inner voxel): w_f = dt g_f, and
/// w_c = 1 - dt (g_0 + ... + g_5), so that N + dt sum_f g_f (N_f - N) = w_c N + sum_f w_f N_f.
inline void diffusionWeights(const float (&gf)[6], float (&w)[7]) {
    float sum = 0.f;
    for (int f = 0; f < 6; ++f) {
        w[1 + f] = kNormalDt * gf[f];
        sum += gf[f];
    }
    w[0] = 1.f - kNormalDt * sum;
}

/// One explicit sub-step of dN/dt = div(g grad N) for inner voxels [b, e), renormalising
/// N to unit length: N' = M / |M| with M = N + dt sum over faces of g_f (N_j - N), as
/// ((+0 + w_c N) + w_0 N_0) + ... + w_5 N_5 (diffusionWeights; iso: g_f = 1, aniso:
/// g_f = (g_i + g_j) / 2; g_f = +0 where the neighbour is missing). The sum starts at +0 and so
/// is never -0: a missing neighbour's term, +-0, leaves its bits as they are. Scalar reference
/// of diffuseRowsAvx2, which computes the same roundings.
void diffuseStep(const InnerBand& inner, const float* g, const NormalField& n, NormalField& out,
                 std::size_t b, std::size_t e) {
    const float *nx = n.x.data(), *ny = n.y.data(), *nz = n.z.data();
    for (std::size_t i = b; i < e; ++i) {
        const float cx = nx[i], cy = ny[i], cz = nz[i];
        float gf[6], w[7];
        for (std::size_t f = 0; f < 6; ++f) {
            const std::int32_t j = inner.nb[f][i];
            gf[f] = j == std::int32_t(i) ? 0.f : g ? 0.5f * (g[i] + g[j]) : 1.f;
        }
        diffusionWeights(gf, w);
        float x = 0.f + w[0] * cx, y = 0.f + w[0] * cy, z = 0.f + w[0] * cz;
        for (std::size_t f = 0; f < 6; ++f) {
            const std::int32_t j = inner.nb[f][i];
            x += w[1 + f] * nx[j];
            y += w[1 + f] * ny[j];
            z += w[1 + f] * nz[j];
        }
        const float len2 = x * x + y * y + z * z;
        const bool ok = len2 > 0.f;
        const float inv = ok ? 1.f / std::sqrt(len2) : 1.f;
        out.x[i] = ok ? x * inv : cx;
        out.y[i] = ok ? y * inv : cy;
        out.z[i] = ok ? z * inv : cz;
    }
}

#if CURVFLOW_X86
/// All bits set in the lanes z whose bit is set in `bits`.
__attribute__((target("avx2"))) inline __m256 laneMask(unsigned bits) {
    const __m256i bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    const __m256i b = _mm256_and_si256(_mm256_set1_epi32(int(bits)), bit);
    return _mm256_castsi256_ps(_mm256_cmpeq_epi32(b, bit));
}

/// The rows holding the six face neighbours of row r (-x, +x, -y, +y, -z, +z) and, per face,
/// the lanes whose neighbour is an inner voxel.
__attribute__((target("avx2"))) inline void rowFaces(const InnerRows& rows, std::size_t r,
                                                     std::int32_t q[6], __m256 mask[6]) {
    const unsigned own = rows.lanes[r];
    for (int f = 0; f < 6; ++f) q[f] = rows.nb[std::size_t(f)][r];
    for (int f = 0; f < 4; ++f) mask[f] = laneMask(rows.lanes[std::size_t(q[f])]);
    mask[4] = laneMask(((own << 1) | (unsigned(rows.lanes[std::size_t(q[4])]) >> 7)) & 0xffu);
    mask[5] = laneMask((own >> 1) | ((unsigned(rows.lanes[std::size_t(q[5])]) & 1u) << 7));
}

/// The -x, +x, -y, +y, -z, +z neighbours of the eight voxels `c` of one row of `field` (row
/// layout), whose neighbour rows are q; a neighbour outside the inner band (mask clear)
/// reads as the voxel itself.
__attribute__((target("avx2"))) inline void rowNeighbours(const float* field, __m256 c,
                                                          const std::int32_t q[6],
                                                          const __m256 mask[6], __m256 nbv[6]) {
    for (int f = 0; f < 4; ++f) {
        nbv[f] = _mm256_blendv_ps(c, _mm256_loadu_ps(field + 8 * std::size_t(q[f])), mask[f]);
    }
    // -z: lane z <- z - 1 and lane 0 <- lane 7 of the row below; +z the other way.
    __m256 v = _mm256_permutevar8x32_ps(c, _mm256_setr_epi32(0, 0, 1, 2, 3, 4, 5, 6));
    v = _mm256_blend_ps(v, _mm256_set1_ps(field[8 * std::size_t(q[4]) + 7]), 0x01);
    nbv[4] = _mm256_blendv_ps(c, v, mask[4]);
    v = _mm256_permutevar8x32_ps(c, _mm256_setr_epi32(1, 2, 3, 4, 5, 6, 7, 7));
    v = _mm256_blend_ps(v, _mm256_set1_ps(field[8 * std::size_t(q[5])]), 0x80);
    nbv[5] = _mm256_blendv_ps(c, v, mask[5]);
}

/// diffusionWeights for rows [b, e), 32 floats per row, eight lanes each: w_c, then the +x, +y
/// and +z faces' w_f. A face is shared by two voxels, so the -x, -y, -z weights of a row are
/// the +x, +y, +z weights of the rows before it (diffuseRowsAvx2 loads them there), and row 0
/// (the empty row) holds zeros. g (row layout) null: iso, g_f = 1; else g_f = (g_i + g_j) / 2.
/// g_f = +0 where either voxel is not an inner voxel. The weights are fixed while the normals
/// diffuse.
__attribute__((target("avx2"))) void diffusionWeightsAvx2(const InnerRows& rows, const float* g,
                                                          float* out, std::size_t b, std::size_t e) {
    const __m256 half = _mm256_set1_ps(0.5f), one = _mm256_set1_ps(1.f),
                 dt = _mm256_set1_ps(kNormalDt);
    for (std::size_t r = std::max<std::size_t>(b, 1); r < e; ++r) {
        std::int32_t q[6];
        __m256 mask[6], gf[6];
        rowFaces(rows, r, q, mask);
        const __m256 own = laneMask(rows.lanes[r]);
        if (g) {
            const __m256 gi = _mm256_loadu_ps(g + 8 * r);
            __m256 gn[6];
            rowNeighbours(g, gi, q, mask, gn);
            for (int f = 0; f < 6; ++f) {
                gf[f] = _mm256_and_ps(_mm256_mul_ps(half, _mm256_add_ps(gi, gn[f])),
                                      _mm256_and_ps(mask[f], own));
            }
        } else {
            for (int f = 0; f < 6; ++f) gf[f] = _mm256_and_ps(one, _mm256_and_ps(mask[f], own));
        }
        float* w = out + 32 * r;
        __m256 sum = _mm256_setzero_ps();
        for (int f = 0; f < 6; ++f) sum = _mm256_add_ps(sum, gf[f]);
        _mm256_storeu_ps(w, _mm256_sub_ps(one, _mm256_mul_ps(dt, sum)));
        for (int a = 0; a < 3; ++a) _mm256_storeu_ps(w + 8 * (1 + a), _mm256_mul_ps(dt, gf[2 * a + 1]));
    }
}

/// diffuseStep for the rows [b, e) of `rows`, eight voxels at a time, with each face's
/// neighbours loaded as one row (no gathers) and diffusionWeightsAvx2's weights. Fields are
/// in row layout (8 floats per row). A missing neighbour reads some finite value (the empty
/// row 0, a lane that is not an inner voxel, or the row itself along z) times its weight +0:
/// no blend is needed. The same operations in the same order as diffuseStep and no FMA: the
/// same bits (tested).
__attribute__((target("avx2"))) void diffuseRowsAvx2(const InnerRows& rows, const float* weights,
                                                     const NormalField& n, NormalField& out,
                                                     std::size_t b, std::size_t e) {
    const float* in[3] = {n.x.data(), n.y.data(), n.z.data()};
    float* to[3] = {out.x.data(), out.y.data(), out.z.data()};
    const __m256 one = _mm256_set1_ps(1.f), zero = _mm256_setzero_ps();
    const __m256i down = _mm256_setr_epi32(0, 0, 1, 2, 3, 4, 5, 6),
                  up = _mm256_setr_epi32(1, 2, 3, 4, 5, 6, 7, 7);
    for (std::size_t r = std::max<std::size_t>(b, 1); r < e; ++r) {
        const unsigned own = rows.lanes[r];
        std::int32_t q[6];
        for (int f = 0; f < 6; ++f) q[f] = rows.nb[std::size_t(f)][r];
        // w_c, then the faces -x .. +z: each - face is the + face of the row before
        const float* wr = weights + 32 * r;
        __m256 w[7];
        w[0] = _mm256_loadu_ps(wr);
        w[1] = _mm256_loadu_ps(weights + 32 * std::size_t(q[0]) + 8);
        w[2] = _mm256_loadu_ps(wr + 8);
        w[3] = _mm256_loadu_ps(weights + 32 * std::size_t(q[2]) + 16);
        w[4] = _mm256_loadu_ps(wr + 16);
        w[6] = _mm256_loadu_ps(wr + 24);
        w[5] = _mm256_blend_ps(_mm256_permutevar8x32_ps(w[6], down),
                               _mm256_set1_ps(weights[32 * std::size_t(q[4]) + 24 + 7]), 0x01);
        __m256 c[3], m[3];
        for (int k = 0; k < 3; ++k) {
            const float* field = in[k];
            c[k] = _mm256_loadu_ps(field + 8 * r);
            __m256 nbv[6];
            for (int f = 0; f < 4; ++f) nbv[f] = _mm256_loadu_ps(field + 8 * std::size_t(q[f]));
            nbv[4] = _mm256_blend_ps(_mm256_permutevar8x32_ps(c[k], down),
                                     _mm256_set1_ps(field[8 * std::size_t(q[4]) + 7]), 0x01);
            nbv[5] = _mm256_blend_ps(_mm256_permutevar8x32_ps(c[k], up),
                                     _mm256_set1_ps(field[8 * std::size_t(q[5])]), 0x80);
            __m256 sum = _mm256_add_ps(zero, _mm256_mul_ps(w[0], c[k]));
            for (int f = 0; f < 6; ++f) sum = _mm256_add_ps(sum, _mm256_mul_ps(w[1 + f], nbv[f]));
            m[k] = sum;
        }
        const __m256 len2 = _mm256_add_ps(
            _mm256_add_ps(_mm256_mul_ps(m[0], m[0]), _mm256_mul_ps(m[1], m[1])), _mm256_mul_ps(m[2], m[2]));
        // Lanes that are not inner voxels keep their value (finite: they are read as neighbours
        // with weight +0).
        const __m256 ok = _mm256_and_ps(_mm256_cmp_ps(len2, zero, _CMP_GT_OQ), laneMask(own));
        const __m256 inv = _mm256_blendv_ps(one, _mm256_div_ps(one, _mm256_sqrt_ps(len2)), ok);
        for (int k = 0; k < 3; ++k) {
            _mm256_storeu_ps(to[k] + 8 * r, _mm256_blendv_ps(c[k], _mm256_mul_ps(m[k], inv), ok));
        }
    }
}

/// InnerBand::axisDiff for the eight voxels `c` of one row of `field` along axis a: central,
/// one-sided where one neighbour is missing, 0 where both are (the same float operations).
__attribute__((target("avx2"))) inline __m256 rowAxisDiff(const float* field, __m256 c, int a,
                                                          const std::int32_t q[6],
                                                          const __m256 mask[6]) {
    __m256 nbv[6];
    rowNeighbours(field, c, q, mask, nbv);
    const __m256 d = _mm256_sub_ps(nbv[2 * a + 1], nbv[2 * a]);
    const __m256 both = _mm256_and_ps(mask[2 * a], mask[2 * a + 1]);
    return _mm256_blendv_ps(d, _mm256_mul_ps(d, _mm256_set1_ps(0.5f)), both);
}

/// expNonPositive, eight lanes: the same float operations in the same order.
__attribute__((target("avx2"))) inline __m256 expNonPositiveAvx2(__m256 x) {
    const __m256 low = _mm256_set1_ps(kExpLow);
    const __m256 in = _mm256_cmp_ps(x, low, _CMP_GE_OQ);
    const __m256 xc = _mm256_blendv_ps(low, x, in);
    const __m256 n = _mm256_round_ps(_mm256_mul_ps(xc, _mm256_set1_ps(kLog2e)),
                                     _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    const __m256 r = _mm256_sub_ps(_mm256_sub_ps(xc, _mm256_mul_ps(n, _mm256_set1_ps(kExpC1))),
                                   _mm256_mul_ps(n, _mm256_set1_ps(kExpC2)));
    __m256 p = _mm256_set1_ps(kExpP[0]);
    for (int i = 1; i < 6; ++i) p = _mm256_add_ps(_mm256_mul_ps(p, r), _mm256_set1_ps(kExpP[i]));
    const __m256 y = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(p, _mm256_mul_ps(r, r)), r),
                                   _mm256_set1_ps(1.f));
    const __m256 scale = _mm256_castsi256_ps(_mm256_slli_epi32(
        _mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)), 23));
    return _mm256_and_ps(_mm256_mul_ps(y, scale), in);
}

/// conductance() and divergence() on rows [b, e) of fields in row layout: g (if not null)
/// from `reg`, div N (if not null) from `n`. The same float operations in the same order.
/// Lanes that are not inner voxels get 0.
__attribute__((target("avx2"))) void conductanceAndDivergenceRows(
    const InnerRows& rows, const NormalField* reg, float inv2mu2, float* g, const NormalField* n,
    float invDx, float* div, std::size_t b, std::size_t e) {
    for (std::size_t r = std::max<std::size_t>(b, 1); r < e; ++r) {
        std::int32_t q[6];
        __m256 mask[6];
        rowFaces(rows, r, q, mask);
        const __m256 own = laneMask(rows.lanes[r]);
        if (g) {
            const float* comp[3] = {reg->x.data(), reg->y.data(), reg->z.data()};
            __m256 c[3];
            for (int k = 0; k < 3; ++k) c[k] = _mm256_loadu_ps(comp[k] + 8 * r);
            __m256 v2 = _mm256_setzero_ps();
            for (int a = 0; a < 3; ++a) {
                for (int k = 0; k < 3; ++k) {
                    const __m256 d = rowAxisDiff(comp[k], c[k], a, q, mask);
                    v2 = _mm256_add_ps(v2, _mm256_mul_ps(d, d));
                }
            }
            const __m256 x = _mm256_mul_ps(_mm256_xor_ps(v2, _mm256_set1_ps(-0.f)),
                                           _mm256_set1_ps(inv2mu2));
            _mm256_storeu_ps(g + 8 * r, _mm256_and_ps(expNonPositiveAvx2(x), own));
        }
        if (div) {
            const float* comp[3] = {n->x.data(), n->y.data(), n->z.data()};
            __m256 d = _mm256_setzero_ps();
            for (int a = 0; a < 3; ++a) {
                d = _mm256_add_ps(d, rowAxisDiff(comp[a], _mm256_loadu_ps(comp[a] + 8 * r), a, q, mask));
            }
            _mm256_storeu_ps(div + 8 * r, _mm256_and_ps(_mm256_mul_ps(d, _mm256_set1_ps(invDx)), own));
        }
    }
}
#endif

#if CURVFLOW_X86
/// Per 8-bit lane mask, 4 bits per entry: expand[m] holds, at lane z, the rank of lane z
/// among the set lanes (where lane z is set); compress[m] holds, at entry j, the lane of
/// the j-th set lane. Row <-> compact conversion is then one permute per row, no branches.
struct LaneTables {
    std::uint32_t expand[256] = {}, compress[256] = {};
    LaneTables() {
        for (unsigned m = 0; m < 256; ++m) {
            unsigned j = 0;
            for (unsigned z = 0; z < 8; ++z) {
                if (!((m >> z) & 1u)) continue;
                expand[m] |= j << (4 * z);
                compress[m] |= z << (4 * j);
                ++j;
            }
        }
    }
};
const LaneTables kLaneTables;

__attribute__((target("avx2"))) inline __m256i unpackNibbles(std::uint32_t w) {
    return _mm256_and_si256(_mm256_srlv_epi32(_mm256_set1_epi32(int(w)),
                                              _mm256_setr_epi32(0, 4, 8, 12, 16, 20, 24, 28)),
                            _mm256_set1_epi32(15));
}
/// All bits set in the first n lanes.
__attribute__((target("avx2"))) inline __m256i firstLanes(int n) {
    return _mm256_cmpgt_epi32(_mm256_set1_epi32(n), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
}

/// Compact (inner-index) values into rows [b, e) of 8 (zero in lanes that are not inner): a
/// masked load of the row's run, one permute.
__attribute__((target("avx2"))) void scatterRowsAvx2(const InnerRows& rows, const float* compact,
                                                     float* out, std::size_t b, std::size_t e) {
    for (std::size_t r = b; r < e; ++r) {
        const unsigned m = rows.lanes[r];
        const __m256 run = _mm256_maskload_ps(compact + rows.first[r], firstLanes(popcount64(m)));
        const __m256 v = _mm256_permutevar8x32_ps(run, unpackNibbles(kLaneTables.expand[m]));
        _mm256_storeu_ps(out + 8 * r, _mm256_and_ps(v, laneMask(m)));
    }
}

/// Rows [b, e) of 8 back into compact values: one permute, a masked store of the row's run.
__attribute__((target("avx2"))) void gatherRowsAvx2(const InnerRows& rows, const float* in,
                                                    float* compact, std::size_t b, std::size_t e) {
    for (std::size_t r = b; r < e; ++r) {
        const unsigned m = rows.lanes[r];
        const __m256 v = _mm256_permutevar8x32_ps(_mm256_loadu_ps(in + 8 * r),
                                                  unpackNibbles(kLaneTables.compress[m]));
        _mm256_maskstore_ps(compact + rows.first[r], firstLanes(popcount64(m)), v);
    }
}

/// scatterRowsAvx2 and gatherRowsAvx2 over all rows.
void scatterRows(const InnerRows& rows, const float* compact, float* out, bool threaded) {
    forEachBlock(rows.rows(), threaded, [&](std::size_t b, std::size_t e) {
        scatterRowsAvx2(rows, compact, out, b, e);
    });
}
void gatherRows(const InnerRows& rows, const float* in, float* compact, bool threaded) {
    forEachBlock(rows.rows(), threaded, [&](std::size_t b, std::size_t e) {
        gatherRowsAvx2(rows, in, compact, b, e);
    });
}
#endif

/// `iterations` sub-steps of diffuseStep over the inner band (the scalar kernel). g empty:
/// conductance 1. `next` is scratch.
void diffuseNormals(const InnerBand& inner, const BigVector<float>& g, int iterations,
                    bool threaded, NormalField& normals, NormalField& next) {
    next.resize(normals.size());
    const float* gv = g.empty() ? nullptr : g.data();
    for (int iter = 0; iter < iterations; ++iter) {
        forEachBlock(inner.size(), threaded, [&](std::size_t b, std::size_t e) {
            diffuseStep(inner, gv, normals, next, b, e);
        });
        std::swap(normals, next);
    }
}

/// Fields of the row pipeline, in row layout (8 floats per row).
struct RowScratch {
    NormalField n, next;
    BigVector<float> g, div, weights;
};

#if CURVFLOW_X86
/// `iterations` sub-steps of diffuseRowsAvx2 on `n` (row layout) with the weights of
/// conductance g (row layout; null: 1), which go to `weights`.
void diffuseRows(const InnerRows& rows, const float* g, int iterations, bool threaded,
                 BigVector<float>& weights, NormalField& n, NormalField& next) {
    if (iterations <= 0) return;
    next.resize(n.size());
    weights.resize(32 * rows.rows());
    std::fill(weights.begin(), weights.begin() + 32, 0.f);  // row 0: no faces
    forEachBlock(rows.rows(), threaded, [&](std::size_t b, std::size_t e) {
        diffusionWeightsAvx2(rows, g, weights.data(), b, e);
    });
    for (int iter = 0; iter < iterations; ++iter) {
        forEachBlock(rows.rows(), threaded, [&](std::size_t b, std::size_t e) {
            diffuseRowsAvx2(rows, weights.data(), n, next, b, e);
        });
        std::swap(n, next);
    }
}

/// div N (1/world units) of normals `n` in row layout, into `out` in the inner band's order
/// (`div` is scratch): the same bits as divergence() on the same values.
void divergenceRows(const InnerRows& rows, const NormalField& n, float invDx, bool threaded,
                    BigVector<float>& div, BigVector<float>& out) {
    div.resize(8 * rows.rows());
    forEachBlock(rows.rows(), threaded, [&](std::size_t b, std::size_t e) {
        conductanceAndDivergenceRows(rows, nullptr, 0.f, nullptr, &n, invDx, div.data(), b, e);
    });
    out.resize(std::size_t(rows.first.back()) + std::size_t(popcount64(rows.lanes.back())));
    gatherRows(rows, div.data(), out.data(), threaded);
}

/// divergenceRows of normals in the inner band's order (scattered into rows in `rs.n`).
void divergenceViaRows(const InnerRows& rows, const NormalField& n0, double dx, bool threaded,
                       RowScratch& rs, BigVector<float>& out) {
    rs.n.resize(8 * rows.rows());
    scatterRows(rows, n0.x.data(), rs.n.x.data(), threaded);
    scatterRows(rows, n0.y.data(), rs.n.y.data(), threaded);
    scatterRows(rows, n0.z.data(), rs.n.z.data(), threaded);
    divergenceRows(rows, rs.n, float(1.0 / dx), threaded, rs.div, out);
}

/// Step 2 and the divergences of step 3 on rows (the AVX2 pipeline): N0 is scattered into rows
/// once; div N0 is taken there; "aniso" diffuses a copy isotropically (the regularisation) and
/// measures its conductance g there; N is diffused (with g); div N is taken on the rows. Only
/// g, div N0 and div N go back to the inner band's order. Every step is the scalar path's
/// computation (conductance, divergence, diffuseStep) on the same values: the same bits (tested).
void processNormalsRows(const InnerRows& rows, const NormalField& n0, bool anisotropic,
                        const EvolverParams& params, double dx, bool threaded, RowScratch& rs,
                        BigVector<float>& g, BigVector<float>& divTarget,
                        BigVector<float>& divNow) {
    const std::size_t n8 = 8 * rows.rows(), count = n0.size();
    auto scatterN0 = [&] {
        rs.n.resize(n8);
        scatterRows(rows, n0.x.data(), rs.n.x.data(), threaded);
        scatterRows(rows, n0.y.data(), rs.n.y.data(), threaded);
        scatterRows(rows, n0.z.data(), rs.n.z.data(), threaded);
    };
    scatterN0();
    const float invDx = float(1.0 / dx);
    auto divergenceOf = [&](const NormalField& n, BigVector<float>& out) {
        divergenceRows(rows, n, invDx, threaded, rs.div, out);
    };
    divergenceOf(rs.n, divNow);
    const float* gv = nullptr;
    if (anisotropic) {
        // the regularised copy in rs.n itself (N0 is scattered again below: cheaper than a
        // third row-layout field of fresh memory)
        diffuseRows(rows, nullptr, params.regularizationIterations, threaded, rs.weights, rs.n,
                    rs.next);
        rs.g.resize(n8);
        const float inv2mu2 = float(1.0 / (2.0 * params.conductance * params.conductance));
        forEachBlock(rows.rows(), threaded, [&](std::size_t b, std::size_t e) {
            conductanceAndDivergenceRows(rows, &rs.n, inv2mu2, rs.g.data(), nullptr, 0.f,
                                         nullptr, b, e);
        });
        g.resize(count);
        gatherRows(rows, rs.g.data(), g.data(), threaded);
        gv = rs.g.data();
        if (params.regularizationIterations > 0) scatterN0();
    }
    diffuseRows(rows, gv, params.normalIterations, threaded, rs.weights, rs.n, rs.next);
    divergenceOf(rs.n, divTarget);
}
#endif

/// Perona-Malik conductance on the normals' variation per voxel, v^2 = sum_a |dN/da|^2
/// (index units, so v is about the angle the normal turns per voxel): g = exp(-v^2/(2 mu^2)).
void conductance(const InnerBand& inner, const NormalField& normals, double mu, bool threaded,
                 BigVector<float>& g) {
    g.resize(inner.size());
    const float inv2mu2 = float(1.0 / (2.0 * mu * mu));
    forEachBlock(inner.size(), threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i) {
            float v2 = 0.f;
            for (int a = 0; a < 3; ++a) {
                for (int c = 0; c < 3; ++c) {
                    const float d = inner.axisDiff(normals[c].data(), i, a);
                    v2 += d * d;
                }
            }
            g[i] = expNonPositive(-v2 * inv2mu2);
        }
    });
}

/// div N (1/world units) by central differences (the scalar path; the AVX2 path takes it on
/// rows: divergenceRows).
void divergence(const InnerBand& inner, const NormalField& normals, double dx, bool threaded,
                BigVector<float>& div) {
    div.resize(inner.size());
    const float invDx = float(1.0 / dx);
    forEachBlock(inner.size(), threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i) {
            float d = 0.f;
            for (int a = 0; a < 3; ++a) {
                d += inner.axisDiff(normals[a].data(), i, a);
            }
            div[i] = d * invDx;
        }
    });
}

/// The gradient FlatBand::gradient computes at voxel i, rounded to floats.
inline void gradientF(const FlatBand& band, std::int32_t i, float (&g)[3]) {
    const openvdb::Vec3d gd = band.gradient(i);
    for (int a = 0; a < 3; ++a) g[a] = float(gd[a]);
}

/// One face of compactCurvature: d / sqrt(d^2 + t1^2 + t2^2) (0 where that is 0), with d the
/// difference of phi across the face and t1, t2 the means of the other two gradient
/// components at its two voxels, in this order of operations.
inline float compactFace(float d, float t1, float t2) {
    const float len2 = (d * d + t1 * t1) + t2 * t2;
    return len2 > 0.f ? d / std::sqrt(len2) : 0.f;
}

/// compactCurvature's kappa (index units, before the 1/dx) at FlatBand voxel i, in floats.
float compactCurvatureAt(const FlatBand& band, std::int32_t i) {
    const Neighbours& v = band.nb[std::size_t(i)];
    float gi[3];
    gradientF(band, i, gi);
    const float gl = std::sqrt((gi[0] * gi[0] + gi[1] * gi[1]) + gi[2] * gi[2]);
    const float inv = gl > 0.f ? 1.f / gl : 0.f;
    const float pi = band.phi[std::size_t(i)];
    float sum = 0.f;
    for (int a = 0; a < 3; ++a) {
        const int c1 = a == 0 ? 1 : 0, c2 = a == 2 ? 1 : 2;  // the other two axes, ascending
        float face[2];
        for (int s = 0; s < 2; ++s) {
            const std::int32_t j = v[std::size_t(2 * a + s)];
            if (j == i) {  // no voxel across this face: the central normal
                face[s] = gi[a] * inv;
                continue;
            }
            float gj[3];
            gradientF(band, j, gj);
            const float pj = band.phi[std::size_t(j)];
            face[s] = compactFace(s ? pj - pi : pi - pj, 0.5f * (gi[c1] + gj[c1]),
                                  0.5f * (gi[c2] + gj[c2]));
        }
        sum += face[1] - face[0];
    }
    return sum;
}

/// The least float f with double(f) >= x: for a float p, |p| < x exactly when |p| < f.
inline float floatAtLeast(double x) {
    float f = static_cast<float>(x);
    if (double(f) < x) f = std::nextafter(f, std::numeric_limits<float>::infinity());
    return f;
}

/// The row kernel's data: phi and the gradients in row layout (computeNormals fills them,
/// see RowCopy), and its scratch.
struct CompactRows {
    BigVector<float> phi, kappa;
    NormalField grad;
    BigVector<std::uint8_t> fixup;
    void resize(const InnerRows& rows) {
        phi.resize(8 * rows.rows());
        grad.resize(8 * rows.rows());
        kappa.resize(8 * rows.rows());
        fixup.resize(rows.rows());
    }
    RowCopy copy(const InnerRows& rows) { return RowCopy{rows.slot.data(), &grad, phi.data()}; }
};

#if CURVFLOW_X86
/// The -x, +x, -y, +y, -z or +z neighbours (face f) of the eight voxels `c` of one row of
/// `field`, whose neighbour rows are q, without masks (lanes whose neighbour is not an inner
/// voxel hold some other value).
__attribute__((target("avx2"), always_inline)) inline __m256 rowFace(const float* field, __m256 c,
                                                                    const std::int32_t q[6],
                                                                    int f) {
    if (f < 4) return _mm256_loadu_ps(field + 8 * std::size_t(q[f]));
    if (f == 4) {  // lane z <- z - 1, lane 0 <- lane 7 of the row below
        return _mm256_blend_ps(
            _mm256_permutevar8x32_ps(c, _mm256_setr_epi32(0, 0, 1, 2, 3, 4, 5, 6)),
            _mm256_set1_ps(field[8 * std::size_t(q[4]) + 7]), 0x01);
    }
    return _mm256_blend_ps(_mm256_permutevar8x32_ps(c, _mm256_setr_epi32(1, 2, 3, 4, 5, 6, 7, 7)),
                           _mm256_set1_ps(field[8 * std::size_t(q[5])]), 0x80);
}

/// compactCurvatureAt * invDx for the lanes of rows [b, e) with |phi| < limit whose six face
/// neighbours are inner voxels, eight at a time with phi and the gradients in row layout
/// (the same float operations in the same order, no FMA: the same bits). Other lanes get 0;
/// the lanes with |phi| < limit and a face neighbour outside the inner band are marked in
/// fixup[r] for the scalar code (they need the central normal or a band voxel's gradient).
__attribute__((target("avx2"))) void compactCurvatureRowsAvx2(
    const InnerRows& rows, const float* phi, const NormalField& grad, float limit, float invDx,
    float* kappa, std::uint8_t* fixup, std::size_t b, std::size_t e) {
    const float* g[3] = {grad.x.data(), grad.y.data(), grad.z.data()};
    const __m256 absMask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff)),
                 lim = _mm256_set1_ps(limit), half = _mm256_set1_ps(0.5f),
                 zero = _mm256_setzero_ps(), scale = _mm256_set1_ps(invDx);
    for (std::size_t r = std::max<std::size_t>(b, 1); r < e; ++r) {
        const unsigned own = rows.lanes[r];
        const __m256 c = _mm256_loadu_ps(phi + 8 * r);
        const unsigned near =
            unsigned(_mm256_movemask_ps(_mm256_cmp_ps(_mm256_and_ps(c, absMask), lim, _CMP_LT_OQ))) & own;
        if (near == 0) {
            _mm256_storeu_ps(kappa + 8 * r, zero);
            fixup[r] = 0;
            continue;
        }
        std::int32_t q[6];
        __m256 mask[6];
        rowFaces(rows, r, q, mask);
        __m256 all = mask[0];
        for (int f = 1; f < 6; ++f) all = _mm256_and_ps(all, mask[f]);
        const unsigned fast = near & unsigned(_mm256_movemask_ps(all));
        fixup[r] = std::uint8_t(near & ~fast);
        __m256 gi[3];
        for (int a = 0; a < 3; ++a) gi[a] = _mm256_loadu_ps(g[a] + 8 * r);
        __m256 sum = zero;
        for (int a = 0; a < 3; ++a) {
            const int c1 = a == 0 ? 1 : 0, c2 = a == 2 ? 1 : 2;
            __m256 face[2];
            for (int s = 0; s < 2; ++s) {
                const int f = 2 * a + s;
                const __m256 pj = rowFace(phi, c, q, f);
                const __m256 d = s ? _mm256_sub_ps(pj, c) : _mm256_sub_ps(c, pj);
                const __m256 t1 = _mm256_mul_ps(half, _mm256_add_ps(gi[c1], rowFace(g[c1], gi[c1], q, f)));
                const __m256 t2 = _mm256_mul_ps(half, _mm256_add_ps(gi[c2], rowFace(g[c2], gi[c2], q, f)));
                const __m256 len2 = _mm256_add_ps(
                    _mm256_add_ps(_mm256_mul_ps(d, d), _mm256_mul_ps(t1, t1)), _mm256_mul_ps(t2, t2));
                face[s] = _mm256_and_ps(_mm256_div_ps(d, _mm256_sqrt_ps(len2)),
                                        _mm256_cmp_ps(len2, zero, _CMP_GT_OQ));
            }
            sum = _mm256_add_ps(sum, _mm256_sub_ps(face[1], face[0]));
        }
        _mm256_storeu_ps(kappa + 8 * r, _mm256_and_ps(_mm256_mul_ps(sum, scale), laneMask(fast)));
    }
}
#endif

/// kappa = div(grad phi / |grad phi|) (1/world units) on the inner band by the compact
/// (staggered) scheme: sum over axes of n_a(i + 1/2) - n_a(i - 1/2), with the face normals
/// n_a(i + 1/2) = D+_a phi / |grad phi|_face, where |grad phi|_face combines D+_a phi with the
/// mean of the other central derivatives at the face's two voxels. A face with a missing
/// voxel contributes the central normal of the voxel itself. Only voxels with |phi| < `limit`
/// (world units) are computed (the rest are 0): the damping uses no others. In floats.
///
/// Why: N0 and both divergences of the refit are central differences, which are blind to an
/// odd-even (+-A checkerboard) ripple of phi along an axis. Such a ripple then survives any
/// number of iterations (0.034 voxel at iteration 10 and 0.037 at 40 on the crease scene's
/// faces) and shows as a stripe texture in total curvature. kappa_c - div N0 is ~0 on smooth
/// surfaces and large on the ripple; "aniso" adds it, times its conductance g so that kept
/// creases keep a zero force. Ripple at iteration 40: 0.005 voxel.
/// `rows` (the AVX2 path, with `cr` the phi and gradients computeNormals put in row layout):
/// eight voxels at a time on the rows, the voxels next to the inner band's edge one at a
/// time; the same bits as without (tested).
void compactCurvature(const FlatBand& band, const InnerBand& inner, const InnerRows* rows,
                      CompactRows& cr, double dx, double limit, bool threaded,
                      BigVector<float>& kappa) {
    kappa.resize(inner.size());
    const float invDx = float(1.0 / dx), limitF = floatAtLeast(limit);
#if CURVFLOW_X86
    if (rows) {
        cr.fixup[0] = 0;  // row 0, the empty row
        forEachBlock(rows->rows(), threaded, [&](std::size_t b, std::size_t e) {
            compactCurvatureRowsAvx2(*rows, cr.phi.data(), cr.grad, limitF, invDx,
                                     cr.kappa.data(), cr.fixup.data(), b, e);
        });
        gatherRows(*rows, cr.kappa.data(), kappa.data(), threaded);
        forEachBlock(rows->rows(), threaded, [&](std::size_t b, std::size_t e) {
            for (std::size_t r = b; r < e; ++r) {
                const unsigned own = rows->lanes[r];
                for (unsigned rest = cr.fixup[r]; rest; rest &= rest - 1) {
                    const unsigned z = unsigned(__builtin_ctz(rest));
                    const std::size_t k =
                        std::size_t(rows->first[r]) + std::size_t(popcount64(own & ((1u << z) - 1u)));
                    kappa[k] = compactCurvatureAt(band, inner.full[k]) * invDx;
                }
            }
        });
        return;
    }
#endif
    (void)rows;
    (void)cr;
    forEachBlock(inner.size(), threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t k = b; k < e; ++k) {
            const std::int32_t i = inner.full[k];
            kappa[k] = std::abs(band.phi[std::size_t(i)]) < limitF ? compactCurvatureAt(band, i) * invDx : 0.f;
        }
    });
}

/// The refit's update of phi on the inner band (step 3), with its change statistics.
struct Refit {
    const std::int32_t* full;  ///< InnerBand::full
    float* phi;                ///< FlatBand::phi
    float* const* value;       ///< FlatBand::value
    const float *divNow, *divTarget, *normGrad;
    const float *g, *kappaC;   ///< "aniso": the odd-even damping's terms; null: none
    double dt, dx;
};

/// The refit for the inner voxels [b, e): phi += dt |grad phi| (div N0 - div N), plus
/// g (kappa_c - div N0) within kRippleBand voxels of the interface ("aniso"), written to the
/// flat band and the leaf buffers; the change (voxels) of the voxels with |phi| < dx goes
/// into `bs`, added in voxel order.
void refitScalar(const Refit& f, std::size_t b, std::size_t e, ChangeSums& bs) {
    for (std::size_t k = b; k < e; ++k) {
        const std::size_t i = std::size_t(f.full[k]);
        const float p = f.phi[i];
        double force = double(f.divNow[k]) - double(f.divTarget[k]);
        if (f.g && std::abs(p) < kRippleBand * f.dx) {
            // odd-even damping, near the interface, edge-stopped
            force += double(f.g[k]) * (double(f.kappaC[k]) - double(f.divNow[k]));
        }
        const float inc = float(f.dt * double(f.normGrad[k]) * force);
        const float q = p + inc;
        f.phi[i] = q;
        *f.value[i] = q;
        if (!std::isfinite(q)) {
            bs.finite = false;
            continue;
        }
        if (std::abs(p) < f.dx) {
            const double dv = inc / f.dx;
            bs.sumSq += dv * dv;
            bs.maxAbs = std::max(bs.maxAbs, std::abs(dv));
            ++bs.count;
        }
    }
}

#if CURVFLOW_X86
/// refitScalar four voxels at a time, for [b, e) with e - b a multiple of 4: the same double
/// and float operations, the damping and the statistics' selection as masks instead of
/// branches (a voxel left out of the sum adds +0, which leaves it as it is), the sum of
/// squares still added voxel by voxel in order: the same bits (tested).
__attribute__((target("avx2"))) void refitAvx2(const Refit& f, std::size_t b, std::size_t e,
                                               ChangeSums& bs) {
    const __m256d dt = _mm256_set1_pd(f.dt), dx = _mm256_set1_pd(f.dx),
                  ripple = _mm256_set1_pd(kRippleBand * f.dx),
                  absMask = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
    const __m128 absMaskF = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff)),
                 maxF = _mm_set1_ps(std::numeric_limits<float>::max());
    __m256d maxAbs = _mm256_set1_pd(bs.maxAbs);
    double sumSq = bs.sumSq;
    std::size_t count = bs.count;
    for (std::size_t k = b; k < e; k += 4) {
        // four loads, not a gather: with _mm_i32gather_ps 20 iterations took 5-6 % longer (Zen 4)
        const std::int32_t* is = f.full + k;
        const __m128 pf = _mm_setr_ps(f.phi[is[0]], f.phi[is[1]], f.phi[is[2]], f.phi[is[3]]);
        const __m256d p = _mm256_cvtps_pd(pf);
        const __m256d now = _mm256_cvtps_pd(_mm_loadu_ps(f.divNow + k));
        __m256d force = _mm256_sub_pd(now, _mm256_cvtps_pd(_mm_loadu_ps(f.divTarget + k)));
        const __m256d absP = _mm256_and_pd(p, absMask);
        if (f.g) {
            const __m256d damp = _mm256_mul_pd(
                _mm256_cvtps_pd(_mm_loadu_ps(f.g + k)),
                _mm256_sub_pd(_mm256_cvtps_pd(_mm_loadu_ps(f.kappaC + k)), now));
            force = _mm256_blendv_pd(force, _mm256_add_pd(force, damp),
                                     _mm256_cmp_pd(absP, ripple, _CMP_LT_OQ));
        }
        const __m128 inc = _mm256_cvtpd_ps(_mm256_mul_pd(
            _mm256_mul_pd(dt, _mm256_cvtps_pd(_mm_loadu_ps(f.normGrad + k))), force));
        const __m128 q = _mm_add_ps(pf, inc);
        alignas(16) float qs[4];
        _mm_store_ps(qs, q);
        for (int l = 0; l < 4; ++l) {
            f.phi[is[l]] = qs[l];
            *f.value[is[l]] = qs[l];
        }
        // finite: |q| <= FLT_MAX (false for NaN)
        const __m128 finite = _mm_cmple_ps(_mm_and_ps(q, absMaskF), maxF);
        if (_mm_movemask_ps(finite) != 0xf) bs.finite = false;
        const __m256d use =
            _mm256_and_pd(_mm256_castsi256_pd(_mm256_cvtepi32_epi64(_mm_castps_si128(finite))),
                          _mm256_cmp_pd(absP, dx, _CMP_LT_OQ));
        const __m256d dv = _mm256_and_pd(_mm256_div_pd(_mm256_cvtps_pd(inc), dx), use);
        maxAbs = _mm256_max_pd(maxAbs, _mm256_and_pd(dv, absMask));
        alignas(32) double sq[4];
        _mm256_store_pd(sq, _mm256_mul_pd(dv, dv));
        sumSq = (((sumSq + sq[0]) + sq[1]) + sq[2]) + sq[3];
        count += std::size_t(popcount64(unsigned(_mm256_movemask_pd(use))));
    }
    alignas(32) double m[4];
    _mm256_store_pd(m, maxAbs);
    bs.maxAbs = std::max(std::max(m[0], m[1]), std::max(m[2], m[3]));
    bs.sumSq = sumSq;
    bs.count = count;
}
#endif

class NormalDiffusionFlow final : public Evolver {
public:
    NormalDiffusionFlow(openvdb::FloatGrid::Ptr phi, const EvolverParams& p, bool anisotropic)
        : Evolver(std::move(phi), p), mAnisotropic(anisotropic) {}
    std::string name() const override { return mAnisotropic ? "aniso" : "iso"; }
    /// The refit is second order like mean-curvature flow: dt <= dx^2 / 6.
    double stableDt() const override {
        const double dx = mGrid->voxelSize()[0];
        return dx * dx / 6.0;
    }
    /// Normals on the inner band (|phi| < 3.5 voxels, gradients one-sided at its edge).
    int requiredHalfWidthVoxels() const override { return levelset::requiredHalfWidthVoxels(3); }

protected:
    bool renormalizationDue() const override {
        return mNearEdge || (mIteration + 1) % std::max(1, mParams.renormEvery) == 0;
    }
    /// Renormalising in place keeps the band while the interface is away from its edge.
    bool renormalizationKeepsBand() const override { return !mNearEdge; }
    /// In place, the voxels keep their leaf-buffer addresses: the flat band stays valid.
    void bandRebuilt(bool topologyChanged) override {
        if (topologyChanged) mBand.nb.clear();
        mPhiLoaded = false;  // renormalised: the leaf buffers hold new values
    }
    bool renormalizesWhenEnergyRises() const override { return true; }
    /// With normalEvery > 1, a processing step whose band is already near its edge would be
    /// followed by a rebuild, and the rebuild by another processing (the target lives on the
    /// inner band's voxels): rebuild first. Typical at the first step of a noisy input, whose
    /// band edge is not at a distance of halfWidth - 1 (the noisy torus at 64 voxels: 2.7
    /// voxels, 0.2 from the trigger; it drifted there by iteration 13, and the 20-iteration
    /// run processed the normals twice).
    bool rebuildBeforeAdvance() override {
        // Normals processed every iteration are never reused: a rebuild costs no processing.
        if (*mParams.normalEvery <= 1) return false;
        const float limit = (float(mHalfWidth) - kProcessEdgeMargin) * float(mGrid->voxelSize()[0]);
        if (!mBand.matches(*mGrid)) {
            // the first step, or the band was rebuilt: processing is due; take the edge from
            // the value masks, since the flat band may have to be built again
            return nearestEdgeDistance(*mGrid, mParams.threaded) < limit;
        }
        if (!processingScheduled()) return false;
        loadBand();
        return bandNearEdge(kProcessEdgeMargin);
    }

    bool advance(double dt, double& rms, double& maxChange) override {
        openvdb::FloatGrid& phi = *mGrid;
        const bool threaded = mParams.threaded;
        const double dx = phi.voxelSize()[0];

        // 1. Normals from phi on the inner band.
        const bool rebuilt = loadBand();
        // With normalEvery K > 1 the normals are processed at every K-th iteration (and after
        // a band rebuild, or when this evolver's iterations were not consecutive); in between
        // phi is refit to the last target on the inner band selected then (ITK's schedule).
        const bool process = rebuilt || processingScheduled();
        mLastIteration = mIteration;
        if (process) {
            // the row pipeline reads the inner band's neighbours from its rows instead
            mInner.select(mBand, kInnerBand * float(dx), threaded, !mVectorized);
            mTargetIteration = mIteration;
        }
        const InnerRows* rows = nullptr;
        if (mVectorized && process) {
            mRows.build(mBand, mInner, threaded);
            rows = &mRows;
        }
        // aniso, vectorized: phi and the gradients in row layout too, for compactCurvature
        RowCopy copy{};
        const RowCopy* rc = nullptr;
        if (mAnisotropic && mVectorized) {
            if (process) mCompact.resize(mRows);
            copy = mCompact.copy(mRows);
            rc = &copy;
        }
        computeNormals(mBand, mInner, dx, threaded, mVectorized, mN0, mNormGrad, rc);

        // 2. Process the normals (anisotropic: conductance from a regularised copy), and take
        //    div N (the refit's target) and div N0 (its first current value).
        if (process) mG.clear();
#if CURVFLOW_X86
        if (rows) {
            processNormalsRows(*rows, mN0, mAnisotropic, mParams, dx, threaded, mRowScratch, mG,
                               mDivTarget, mDivNow);
        }
#endif
        if (!rows && process) {
            mNormals = mN0;
            if (mAnisotropic) {
                mRegularised = mN0;
                diffuseNormals(mInner, {}, mParams.regularizationIterations, threaded,
                               mRegularised, mScratch);
                conductance(mInner, mRegularised, mParams.conductance, threaded, mG);
            }
            diffuseNormals(mInner, mG, mParams.normalIterations, threaded, mNormals, mScratch);
            divergence(mInner, mNormals, dx, threaded, mDivTarget);
        }

        // 3. Refit phi: dphi/dt = |grad phi| (div N0 - div N); outer band left to the tracker.
        double sumSq = 0.0;
        maxChange = 0.0;
        bool finite = true;
        for (int r = 0; r < mParams.refitIterations && finite; ++r) {
            if (r > 0) computeNormals(mBand, mInner, dx, threaded, mVectorized, mN0, mNormGrad, rc);
            if (r > 0 || !rows) {  // a processing step on rows has it already
#if CURVFLOW_X86
                if (mVectorized) {
                    divergenceViaRows(mRows, mN0, dx, threaded, mRowScratch, mDivNow);
                } else
#endif
                {
                    divergence(mInner, mN0, dx, threaded, mDivNow);
                }
            }
            if (mAnisotropic) {
                compactCurvature(mBand, mInner, mVectorized ? &mRows : nullptr, mCompact, dx,
                                 kRippleBand * dx, threaded, mKappaC);
            }
            // Force and update in one pass; the change statistics per block of forEachBlock
            // (fixed blocks), added in block order: the same sums on any thread count.
            const std::size_t nBlocks = (mInner.size() + kBlock - 1) / kBlock;
            mBlockSums.assign(nBlocks, ChangeSums{});
            const Refit refit{mInner.full.data(), mBand.phi.data(), mBand.value.data(),
                              mDivNow.data(), mDivTarget.data(), mNormGrad.data(),
                              mAnisotropic ? mG.data() : nullptr,
                              mAnisotropic ? mKappaC.data() : nullptr, dt, dx};
            forEachBlock(mInner.size(), threaded, [&](std::size_t b, std::size_t e) {
                ChangeSums& bs = mBlockSums[b / kBlock];
#if CURVFLOW_X86
                if (mVectorized) {
                    const std::size_t e4 = b + (e - b) / 4 * 4;
                    refitAvx2(refit, b, e4, bs);
                    b = e4;  // the last voxels one at a time
                }
#endif
                refitScalar(refit, b, e, bs);
            });
            ChangeSums c;
            for (const ChangeSums& bs : mBlockSums) {
                c.sumSq += bs.sumSq;
                c.maxAbs = std::max(c.maxAbs, bs.maxAbs);
                c.count += bs.count;
                c.finite = c.finite && bs.finite;
            }
            sumSq += c.rms() * c.rms();
            maxChange = std::max(maxChange, c.maxAbs);
            finite = c.finite;
        }
        rms = std::sqrt(sumSq);

        // 4. Has the interface come near the band's edge? (Then rebuild it now.)
        mNearEdge = bandNearEdge(kEdgeMargin);
        return finite;
    }

private:
    /// Build the flat band if phi's topology changed (@return true then), and load phi into
    /// it unless it is current (the refit writes both; a renormalisation only the grid).
    bool loadBand() {
        const bool rebuilt = !mBand.matches(*mGrid);
        if (rebuilt) mBand.build(*mGrid, mParams.threaded);
        if (rebuilt || !mPhiLoaded) mBand.load(mParams.threaded);
        mPhiLoaded = true;
        return rebuilt;
    }
    /// Processing due by the schedule (or because iterations were not consecutive).
    bool processingScheduled() const {
        return mTargetIteration < 0 || mIteration != mLastIteration + 1 ||
               mIteration % std::max(1, *mParams.normalEvery) == 0;
    }
    /// Whether an edge voxel of the loaded band is nearer the interface than halfWidth -
    /// margin voxels.
    bool bandNearEdge(float margin) const {
        const float edgeLimit = (float(mHalfWidth) - margin) * float(mGrid->voxelSize()[0]);
        for (const std::int32_t i : mBand.edge) {
            if (std::abs(mBand.phi[std::size_t(i)]) < edgeLimit) return true;
        }
        return false;
    }

    bool mAnisotropic;
    bool mNearEdge = false;
    bool mPhiLoaded = false;  ///< mBand.phi equals the grid's values (see advance)
    bool mVectorized = mParams.vectorized && cpuHasAvx2Fma();
    int mTargetIteration = -1;  ///< iteration whose normals mDivTarget and mG hold; -1: none
    int mLastIteration = -2;    ///< the iteration of the last advance()
    FlatBand mBand;
    InnerBand mInner;
    InnerRows mRows;
    RowScratch mRowScratch;
    NormalField mN0, mNormals, mRegularised, mScratch;
    CompactRows mCompact;  ///< aniso, vectorized: phi and the gradients in row layout
    BigVector<float> mNormGrad, mDivTarget, mDivNow, mG;
    std::vector<ChangeSums> mBlockSums;  ///< the refit's change statistics per block
    BigVector<float> mKappaC;
};
}  // namespace

std::unique_ptr<Evolver> makeNormalDiffusionFlow(openvdb::FloatGrid::Ptr phi,
                                                 const EvolverParams& params, bool anisotropic) {
    return std::make_unique<NormalDiffusionFlow>(std::move(phi), params, anisotropic);
}

}  // namespace curvflow::levelset::detail
