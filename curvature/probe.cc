// SPDX-License-Identifier: Apache-2.0
/// @file curvature/probe.cc
/// @brief Separable convolution probe (paper Sec. 4): per-axis weights, an S^3 neighbourhood
/// fetched from the leaf buffers once per cell, contractions, chain rule to world.
///
/// Two contractions, chosen per probe object: portable scalar loops (z -> y -> x: the z-row
/// dot products first), and, where the CPU has AVX2 and FMA (checked once at run time; the
/// build stays portable), x -> y -> z over z-rows held as 4-double vectors, which needs no
/// horizontal sum until the last 10 dot products. They agree to round-off.
///
/// Multiply-adds per probe (S = support, D = kernel degree), the arithmetic limit quoted in
/// docs/benchmarks.md:
///   weights: 3 axes x (value + d1 + d2 as needed) x S x D       (Horner)
///   Need::Value:    S^3 + S^2 + S
///   Need::Gradient: 2 S^3 + 3 S^2 + 4 S
///   Need::Hessian:  3 S^3 + 6 S^2 + 10 S
/// For S = 4 (cubic, D = 3): Hessian 328 + weights 108 = 436 multiply-adds; then 3 + 27 more
/// for the chain rule g = J^T g_i (when the map is not a pure scale), H = J^T H_i J.
#include "curvature/probe.h"

#include <Eigen/LU>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <type_traits>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define CF_PROBE_X86 1
#include <immintrin.h>
#else
#define CF_PROBE_X86 0
#endif

#include "curvature/util/cpu.h"
#include "curvature/util/error.h"
#include "curvature/util/math.h"

namespace curvflow::curvature {

namespace {

/// worldFromIndex of a grid as (A, t): xWorld = A xIndex + t. @throw ConfigError if not affine
void affineOf(const openvdb::FloatGrid& grid, Eigen::Matrix3d& A, Eigen::Vector3d& t) {
    const openvdb::math::Transform& xform = grid.transform();
    CF_CHECK(ConfigError, xform.isLinear(), "grid '", grid.getName(),
             "': the probe needs an affine index-to-world map, got map type '", xform.mapType(),
             "' [hint: resample onto a linear transform]");
    const openvdb::math::AffineMap::Ptr affine = xform.baseMap()->getAffineMap();
    const openvdb::math::Mat4d m = affine->getMat4();  // row-vector convention: w = i * m
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) A(r, c) = m(c, r);
        t[r] = m(3, r);
    }
    CF_CHECK(ConfigError, std::abs(A.determinant()) > 0.0, "grid '", grid.getName(),
             "': singular index-to-world map");
}

}  // namespace

template <int S>
void ProbeT<S>::setTable(WeightTable& table, const Kernel1D& k) {
    const int ks = k.support();
    CF_CHECK(ConfigError, ks <= S && ks % 2 == 0, "kernel '", k.spec(), "' has support ", ks,
             ", more than the probe's ", S);
    CF_CHECK(ConfigError, k.degree() <= kMaxDegree, "kernel '", k.spec(), "' has degree ",
             k.degree(), ", more than the probe's limit ", kMaxDegree);
    table = WeightTable{};
    table.degree = k.degree();
    const int pad = (S - ks) / 2;
    const int n = k.degree() + 1;
    const std::vector<double>& coef = k.coefficients();
    // Kernel1D::weights: weight idx (j = idx - ks/2 + 1) is piece p = ks - 1 - idx at u = t.
    for (int idx = 0; idx < ks; ++idx) {
        const int p = ks - 1 - idx;
        for (int i = 0; i < n; ++i) table.c[i][pad + idx] = coef[static_cast<std::size_t>(p) * n + i];
    }
}

template <int S>
double ProbeT<S>::valueBoundFactor(const WeightTable& table) {
    // Partition of unity: the S weight polynomials sum to the constant 1 (coefficient-wise).
    for (int i = 0; i <= table.degree; ++i) {
        double sum = 0.0;
        for (int j = 0; j < S; ++j) sum += table.c[i][j];
        if (std::abs(sum - (i == 0 ? 1.0 : 0.0)) > 1e-12) return 0.0;
    }
    // l(t) = sum_j |w_j(t)| on [0, 1]: its largest sample on a grid of N + 1 points plus the
    // largest change between grid points (Lipschitz bound sum_j sum_i i |c_ij| over half a
    // grid step) is a rigorous upper bound. The 3D weights are products: L = l^3.
    constexpr int kN = 4096;
    double lip = 0.0;
    for (int i = 1; i <= table.degree; ++i) {
        for (int j = 0; j < S; ++j) lip += i * std::abs(table.c[i][j]);
    }
    double l = 0.0;
    double w[kRow];
    for (int k = 0; k <= kN; ++k) {
        weights(table, static_cast<double>(k) / kN, w);
        double sum = 0.0;
        for (int j = 0; j < S; ++j) sum += std::abs(w[j]);
        l = std::max(l, sum);
    }
    l += lip * 0.5 / kN;
    return l * l * l;
}

/// Horner over all kRow weights at once (the padding columns evaluate to 0).
template <int S>
inline void ProbeT<S>::weights(const WeightTable& table, double t, double* w) {
    for (int j = 0; j < kRow; ++j) w[j] = table.c[table.degree][j];
    for (int i = table.degree - 1; i >= 0; --i) {
        for (int j = 0; j < kRow; ++j) w[j] = w[j] * t + table.c[i][j];
    }
}

template <int S>
bool ProbeT<S>::cpuHasAvx2Fma() {
    return curvflow::cpuHasAvx2Fma();
}

template <int S>
ProbeT<S>::ProbeT(const openvdb::FloatGrid& grid, const FilterSet& filters)
    : mGrid(&grid), mFilters(filters), mAccessor(grid.getConstAccessor()) {
    CF_CHECK(ConfigError, filters.support() <= S, "filter set '", filters.spec(), "' has support ",
             filters.support(), ", more than the probe's ", S);
    setTable(mTable[0], filters.value);
    setTable(mTable[1], filters.d1);
    setTable(mTable[2], filters.d2);
    Eigen::Matrix3d A;
    Eigen::Vector3d t;
    affineOf(grid, A, t);
    mJ = A.inverse();
    mIndexOffset = -(mJ * t);
    mJDiagonal = mJ(0, 1) == 0.0 && mJ(0, 2) == 0.0 && mJ(1, 0) == 0.0 && mJ(1, 2) == 0.0 &&
                 mJ(2, 0) == 0.0 && mJ(2, 1) == 0.0;
    for (auto& cube : mCubes) {
        for (double& c : cube) c = 0.0;  // the z-padding stays 0 for good
    }
}

LeafTable::LeafTable(const openvdb::FloatGrid& grid) : mGrid(&grid) {
    using LeafT = openvdb::FloatTree::LeafNodeType;
    static_assert(LeafT::LOG2DIM == 3, "LeafTable assumes 8^3 leaves");
    const openvdb::FloatTree& tree = grid.tree();
    const std::size_t leaves = tree.leafCount();
    if (leaves == 0) return;
    openvdb::Coord lo(std::numeric_limits<int>::max()), hi(std::numeric_limits<int>::min());
    for (auto it = tree.cbeginLeaf(); it; ++it) {
        lo.minComponent(it->origin());
        hi.maxComponent(it->origin());
    }
    std::size_t cells = 1;
    for (int a = 0; a < 3; ++a) {
        // the cells the leaves span, and one more: the empty layer past the last leaf
        // (LeafTable::strideX())
        const std::int64_t n = ((std::int64_t(hi[a]) - lo[a]) >> 3) + 2;
        if (n > std::int64_t(kMaxCells)) return;
        mDim[a] = unsigned(n);
        cells *= std::size_t(n);
        if (cells > kMaxCells) break;
    }
    if (cells > kMaxCells || cells > kMinFill * leaves) {
        mDim[0] = mDim[1] = mDim[2] = 0;
        return;
    }
    mLo = lo;
    mEntries.resize(cells);
    using MaskT = openvdb::util::NodeMask<LeafT::LOG2DIM>;
    for (auto it = tree.cbeginLeaf(); it; ++it) {
        const MaskT& mask = it->getValueMask();
        static const std::array<std::uint8_t, 64> kAllOn = [] {
            std::array<std::uint8_t, 64> a{};
            a.fill(0xFF);
            return a;
        }();
        Entry e;
        e.data = it->buffer().data();  // (loads a delayed-loading buffer now, once)
        e.maskBytes = kAllOn.data();
        if (!mask.isOn()) {
            // the mask's words as bytes: byte (8 x + y) holds the z-bits of leaf row (x, y)
            e.activeBytes = reinterpret_cast<const std::uint8_t*>(
                &const_cast<MaskT&>(mask).template getWord<std::uint64_t>(0));
            e.maskBytes = e.activeBytes;
        }
        mEntries[std::size_t(find(it->origin()) - mEntries.data())] = e;
    }
    // the neighbour bits: cells of the empty last layer (no leaf) keep 0 and are never read
    const std::size_t sx = strideX(), sy = strideY();
    for (unsigned i = 0; i + 1 < mDim[0]; ++i) {
        for (unsigned j = 0; j + 1 < mDim[1]; ++j) {
            for (unsigned k = 0; k + 1 < mDim[2]; ++k) {
                Entry* e = &mEntries[(std::size_t(i) * mDim[1] + j) * mDim[2] + k];
                if (!e->data) continue;
                for (unsigned o = 0; o < 8; ++o) {
                    const Entry& n = e[(o & 1) * sx + ((o >> 1) & 1) * sy + ((o >> 2) & 1)];
                    if (n.data) e->present |= std::uint8_t(1u << o);
                    if (n.data && !n.activeBytes) e->dense |= std::uint8_t(1u << o);
                }
            }
        }
    }
}

template <int S>
void ProbeT<S>::setLeafTable(const LeafTable* table) {
    CF_CHECK(ConfigError, table == nullptr || &table->grid() == mGrid,
             "probe: the leaf table is of another grid");
    mLeafTable = table && !table->empty() ? table : nullptr;
    for (LeafSlot& slot : mLeafSlots) slot.valid = false;
    mCachedLo = openvdb::Coord(std::numeric_limits<int>::max());
}

template <int S>
void ProbeT<S>::fillSlot(LeafSlot& slot, const openvdb::Coord& origin) {
    using LeafT = openvdb::FloatTree::LeafNodeType;
    static_assert(LeafT::LOG2DIM == 3, "leafSlot assumes 8^3 leaves");
    slot.valid = true;
    slot.origin = origin;
    if (mLeafTable) {
        if (const LeafTable::Entry* e = mLeafTable->find(origin); e && e->data) {
            // a leaf whose voxels are all active reads like an active tile's mask
            slot.data = e->data;
            slot.activeBytes = e->activeBytes;
            slot.dense = e->activeBytes == nullptr;
            slot.tileActive = 0xFF;
            return;
        }
    }
    if (const LeafT* leaf = mAccessor.probeConstLeaf(origin)) {
        using MaskT = openvdb::util::NodeMask<LeafT::LOG2DIM>;
        const MaskT& mask = leaf->getValueMask();
        slot.data = leaf->buffer().data();
        // the mask's words as bytes: byte (8 x + y) holds the z-bits of leaf row (x, y)
        slot.activeBytes = reinterpret_cast<const std::uint8_t*>(
            &const_cast<MaskT&>(mask).template getWord<std::uint64_t>(0));
        slot.dense = mask.isOn();
    } else {
        float value = 0.0f;
        const bool on = mAccessor.probeValue(origin, value);
        slot.data = nullptr;
        slot.activeBytes = nullptr;
        for (float& v : slot.tileRow) v = value;
        slot.tileActive = on ? 0xFF : 0x00;
        slot.dense = on;
    }
}

template <int S>
template <int NZ, class CopyRow>
__attribute__((always_inline)) inline bool ProbeT<S>::fetchRows(
    const openvdb::Coord& lo, const LeafSlot* const (&slots)[2][2][2], bool checkMasks,
    CopyRow copyRow) {
    const int bx = lo[0] & 7, by = lo[1] & 7, z0 = lo[2] & 7;  // z0 + NZ <= 8
    constexpr unsigned kBitsA = (1u << NZ) - 1u, kBitsB = (1u << (S - NZ)) - 1u;
    bool allActive = true;
    for (int x = 0; x < S; ++x) {
        const int ix = (bx + x) >> 3, lx = (bx + x) & 7;
        for (int y = 0; y < S; ++y) {
            const int iy = (by + y) >> 3, ly = (by + y) & 7;
            const unsigned row = static_cast<unsigned>((lx << 3) | ly);  // leaf row (lx, ly)
            double* dst = mCubes[mCubeSlot] + (x * S + y) * kRow;
            const LeafSlot& a = *slots[ix][iy][0];
            const float* ra = a.data ? a.data + (row << 3) : a.tileRow;
            if constexpr (NZ < S) {
                const LeafSlot& b = *slots[ix][iy][1];
                copyRow(dst, ra, b.data ? b.data + (row << 3) : b.tileRow, z0);
                if (checkMasks) {
                    const unsigned ma = a.activeBytes ? a.activeBytes[row] : a.tileActive;
                    const unsigned mb = b.activeBytes ? b.activeBytes[row] : b.tileActive;
                    allActive &= ((ma >> z0) & kBitsA) == kBitsA && (mb & kBitsB) == kBitsB;
                }
            } else {
                copyRow(dst, ra, ra, z0);
                if (checkMasks) {
                    const unsigned ma = a.activeBytes ? a.activeBytes[row] : a.tileActive;
                    allActive &= ((ma >> z0) & kBitsA) == kBitsA;
                }
            }
        }
    }
    return allActive;
}

#if CF_PROBE_X86
template <int S>
template <int NZ>
__attribute__((target("avx2"), flatten)) bool ProbeT<S>::fetchRowsAvx2(
    const openvdb::Coord& lo, const LeafSlot* const (&slots)[2][2][2], bool checkMasks) {
    static_assert(kRow == 4 || kRow == 8, "AVX2 rows are 4 or 8 doubles");
    // A z-row of a leaf (or a tile's row) holds 8 floats, so every load below stays in it.
    // Lanes at or beyond S come out 0 (the cube's z-padding).
    auto copyRow = [](double* dst, const float* ra, const float* rb, int z0)
                       __attribute__((target("avx2"))) {
        if constexpr (kRow == 4) {
            __m128 v;
            if constexpr (NZ == S) {
                v = _mm_loadu_ps(ra + z0);  // z0 + 4 <= 8
            } else {  // z0 = 8 - NZ: ra[z0, 8) to lanes [0, NZ), rb[0, 4 - NZ) to [NZ, 4)
                v = _mm_or_ps(
                    _mm_castsi128_ps(_mm_srli_si128(_mm_castps_si128(_mm_loadu_ps(ra + 4)),
                                                    4 * (4 - NZ))),
                    _mm_castsi128_ps(_mm_slli_si128(_mm_castps_si128(_mm_loadu_ps(rb)), 4 * NZ)));
            }
            _mm256_store_pd(dst, _mm256_cvtps_pd(v));
        } else {
            const __m256i inS = _mm256_cmpgt_epi32(_mm256_set1_epi32(S),
                                                   _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
            __m256 v;
            if constexpr (NZ == S) {
                v = _mm256_maskload_ps(ra + z0, inS);  // lanes [0, S): z0 + S <= 8
            } else {  // z0 = 8 - NZ: lane l < NZ takes ra[z0 + l], lane l >= NZ rb[l - NZ]
                constexpr int z = 8 - NZ;
                const __m256i fromA = _mm256_setr_epi32(z & 7, (z + 1) & 7, (z + 2) & 7,
                                                        (z + 3) & 7, (z + 4) & 7, (z + 5) & 7,
                                                        (z + 6) & 7, (z + 7) & 7);
                const __m256i fromB = _mm256_setr_epi32(-NZ & 7, (1 - NZ) & 7, (2 - NZ) & 7,
                                                        (3 - NZ) & 7, (4 - NZ) & 7, (5 - NZ) & 7,
                                                        (6 - NZ) & 7, (7 - NZ) & 7);
                const __m256 inA = _mm256_castsi256_ps(_mm256_cmpgt_epi32(
                    _mm256_set1_epi32(NZ), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7)));
                v = _mm256_blendv_ps(_mm256_permutevar8x32_ps(_mm256_loadu_ps(rb), fromB),
                                     _mm256_permutevar8x32_ps(_mm256_loadu_ps(ra), fromA), inA);
                v = _mm256_and_ps(v, _mm256_castsi256_ps(inS));
            }
            _mm256_store_pd(dst, _mm256_cvtps_pd(_mm256_castps256_ps128(v)));
            _mm256_store_pd(dst + 4, _mm256_cvtps_pd(_mm256_extractf128_ps(v, 1)));
        }
    };
    return fetchRows<NZ>(lo, slots, checkMasks, copyRow);
}
#endif

#if CF_PROBE_X86
namespace {
/// The S x S z-rows of a footprint whose first leaf is e0 (the leaf at +x is e0 + sx, at +y
/// e0 + sy, at +z e0 + 1; sx or sy 0 along an axis the footprint does not cross), as doubles
/// into cube ([x][y][z], rows of KR doubles, lanes at or beyond S set to 0); @return the
/// active bits of the rows, ANDed (bit z: voxel z of every row is active). CrossZ: the rows
/// run into the next leaf along z (for a raster-sorted list the same from one probe to the
/// next, so the branch predicts well); without it a 4-wide row is a single load.
template <int S, int KR, bool Dense, bool CrossZ>
__attribute__((target("avx2"))) unsigned copyTableRows(double* cube, const LeafTable::Entry* e0,
                                                       std::size_t sx, std::size_t sy, int bx,
                                                       int by, int z0) {
    // Row (x, y): source lanes j >= z0 of the first leaf's z-run and j < z0 of the next
    // leaf's, then lane l <- source lane (z0 + l) & 7.
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256i perm = _mm256_and_si256(_mm256_add_epi32(lane, _mm256_set1_epi32(z0)),
                                          _mm256_set1_epi32(7));
    const __m256 fromA = _mm256_castsi256_ps(_mm256_cmpgt_epi32(lane, _mm256_set1_epi32(z0 - 1)));
    const __m256 inS = _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_set1_epi32(S), lane));
    unsigned active = ~0u;
    for (int x = 0; x < S; ++x) {
        const int lx = (bx + x) & 7;
        const LeafTable::Entry* ex = e0 + std::size_t((bx + x) >> 3) * sx;
        for (int y = 0; y < S; ++y) {
            const int ly = (by + y) & 7;
            const LeafTable::Entry& ea = ex[std::size_t((by + y) >> 3) * sy];
            const unsigned row = unsigned((lx << 3) | ly);
            double* dst = cube + (x * S + y) * KR;
            if constexpr (KR == 4 && !CrossZ) {
                _mm256_store_pd(dst, _mm256_cvtps_pd(_mm_loadu_ps(ea.data + (row << 3) + z0)));
                if constexpr (!Dense) {
                    active &= unsigned(ea.maskBytes[row]) >> z0;
                }
                continue;
            }
            const LeafTable::Entry& eb = (&ea)[CrossZ ? 1 : 0];
            const __m256 a = _mm256_loadu_ps(ea.data + (row << 3));
            const __m256 b = _mm256_loadu_ps(eb.data + (row << 3));
            __m256 v = _mm256_permutevar8x32_ps(_mm256_blendv_ps(b, a, fromA), perm);
            if constexpr (KR == 4) {
                _mm256_store_pd(dst, _mm256_cvtps_pd(_mm256_castps256_ps128(v)));
            } else {
                v = _mm256_and_ps(v, inS);
                _mm256_store_pd(dst, _mm256_cvtps_pd(_mm256_castps256_ps128(v)));
                _mm256_store_pd(dst + 4, _mm256_cvtps_pd(_mm256_extractf128_ps(v, 1)));
            }
            if constexpr (!Dense) {
                active &= (unsigned(ea.maskBytes[row]) >> z0) |
                          (unsigned(eb.maskBytes[row]) << (8 - z0));
            }
        }
    }
    (void)inS;
    return active;
}
}  // namespace
#endif

template <int S>
bool ProbeT<S>::fetchFromTable(const openvdb::Coord& lo) {
#if CF_PROBE_X86
    if constexpr (kRow % 4 == 0) {
        const LeafTable::Entry* e0 = mLeafTable->find(lo & ~7);
        if (!e0) return false;
        const int bx = lo[0] & 7, by = lo[1] & 7, z0 = lo[2] & 7;
        const bool cx = bx + S > 8, cy = by + S > 8, cz = z0 + S > 8;  // crosses into the next leaf
        // the offsets (dx | dy << 1 | dz << 2) of the leaves a footprint crossing `c` reaches
        static constexpr std::uint8_t kReached[8] = {0x01, 0x03, 0x05, 0x0F,
                                                     0x11, 0x33, 0x55, 0xFF};
        const unsigned reached = kReached[unsigned(cx) | unsigned(cy) << 1 | unsigned(cz) << 2];
        // a tile, the background or a cell past the table: the general path
        if ((e0->present & reached) != reached) return false;
        const bool dense = (e0->dense & reached) == reached;
        // e0 holds a leaf, so it is not in the empty layer past the box's last leaves, and
        // e0 plus any of these strides is still an entry of the table
        // (masks, not branches: cx and cy are as good as random from one probe to the next)
        const std::size_t sx = mLeafTable->strideX() & (std::size_t(0) - std::size_t(cx)),
                          sy = mLeafTable->strideY() & (std::size_t(0) - std::size_t(cy));
        constexpr unsigned kFull = (1u << S) - 1u;
        const unsigned active =
            cz ? (dense ? copyTableRows<S, kRow, true, true>(mCubes[mCubeSlot], e0, sx, sy, bx, by, z0)
                        : copyTableRows<S, kRow, false, true>(mCubes[mCubeSlot], e0, sx, sy, bx, by, z0))
               : (dense ? copyTableRows<S, kRow, true, false>(mCubes[mCubeSlot], e0, sx, sy, bx, by, z0)
                        : copyTableRows<S, kRow, false, false>(mCubes[mCubeSlot], e0, sx, sy, bx, by, z0));
        ++mFetches;
        ++mTableFetches;
        mCubeAllActive = (active & kFull) == kFull;
        mCubeRangeValid = false;
        mCachedLo = lo;
        return true;
    }
#endif
    (void)lo;
    return false;
}

template <int S>
void ProbeT<S>::fetch(const openvdb::Coord& lo) {
    using LeafT = openvdb::FloatTree::LeafNodeType;
    constexpr int kDim = LeafT::DIM;  // 8
    static_assert(S <= kDim, "footprint wider than a leaf");
    if (mLeafTable && mVectorized && fetchFromTable(lo)) return;
    ++mFetches;
    // The footprint [lo, lo + S)^3 meets at most two leaves along each axis.
    const openvdb::Coord base = lo & ~(kDim - 1);
    const int n[3] = {(lo[0] & (kDim - 1)) + S > kDim ? 2 : 1,
                      (lo[1] & (kDim - 1)) + S > kDim ? 2 : 1,
                      (lo[2] & (kDim - 1)) + S > kDim ? 2 : 1};
    const LeafSlot* slots[2][2][2] = {};
    bool dense = true;
    for (int ix = 0; ix < n[0]; ++ix) {
        for (int iy = 0; iy < n[1]; ++iy) {
            for (int iz = 0; iz < n[2]; ++iz) {
                const LeafSlot& s = leafSlot(base.offsetBy(kDim * ix, kDim * iy, kDim * iz));
                slots[ix][iy][iz] = &s;
                dense &= s.dense;
            }
        }
    }
    const int nz = std::min(S, kDim - (lo[2] & (kDim - 1)));  // z-run in the first leaf
    bool allActive = true;
    // NZ a template argument: fixed-length row copies, one branch per fetch, not per row
    auto rows = [&](auto nzConstant) {
        constexpr int NZ = decltype(nzConstant)::value;
#if CF_PROBE_X86
        if constexpr (kRow % 4 == 0) {
            if (mVectorized) return fetchRowsAvx2<NZ>(lo, slots, !dense);
        }
#endif
        return fetchRows<NZ>(lo, slots, !dense, [](double* dst, const float* ra,
                                                   const float* rb, int z0) {
            for (int z = 0; z < NZ; ++z) dst[z] = ra[z0 + z];
            for (int z = 0; z < S - NZ; ++z) dst[NZ + z] = rb[z];
        });
    };
    using std::integral_constant;
    switch (nz) {
        case 1: allActive = rows(integral_constant<int, 1>()); break;
        case 2: allActive = rows(integral_constant<int, (S >= 2 ? 2 : 1)>()); break;
        case 3: allActive = rows(integral_constant<int, (S >= 3 ? 3 : 1)>()); break;
        case 4: allActive = rows(integral_constant<int, (S >= 4 ? 4 : 1)>()); break;
        case 5: allActive = rows(integral_constant<int, (S >= 5 ? 5 : 1)>()); break;
        case 6: allActive = rows(integral_constant<int, (S >= 6 ? 6 : 1)>()); break;
        case 7: allActive = rows(integral_constant<int, (S >= 7 ? 7 : 1)>()); break;
        default: allActive = rows(integral_constant<int, (S >= 8 ? 8 : 1)>()); break;
    }
    mCubeAllActive = allActive;
    mCubeRangeValid = false;
    mCachedLo = lo;
}

template <int S>
bool ProbeT<S>::cellValueBounds(const Eigen::Vector3d& xIndex, double& lo, double& hi,
                                std::uint32_t& flags) {
    constexpr double kFar = 1e9;
    if (valueAbsWeightSum() <= 0.0 ||
        !(std::abs(xIndex[0]) < kFar && std::abs(xIndex[1]) < kFar && std::abs(xIndex[2]) < kFar)) {
        return false;
    }
    const openvdb::Coord c(static_cast<int>(std::floor(xIndex[0])) - S / 2 + 1,
                           static_cast<int>(std::floor(xIndex[1])) - S / 2 + 1,
                           static_cast<int>(std::floor(xIndex[2])) - S / 2 + 1);
    if (c != mCachedLo) fetch(c);
    flags = mCubeAllActive ? kProbeOk : kOutsideBand;
    if (!mCubeRangeValid) {
        const double* cube = mCubes[mCubeSlot];
        double m = cube[0], M = cube[0];
        bool nan = false;
        for (int r = 0; r < S * S; ++r) {
            for (int z = 0; z < S; ++z) {  // not the row's zero padding
                const double v = cube[r * kRow + z];
                m = std::min(m, v);
                M = std::max(M, v);
                nan |= std::isnan(v);
            }
        }
        mCubeMin = m;
        mCubeMax = M;
        mCubeHasNaN = nan;
        mCubeRangeValid = true;
    }
    if (mCubeHasNaN) return false;
    const double mid = 0.5 * (mCubeMin + mCubeMax);
    const double half = 0.5 * (mCubeMax - mCubeMin) * mValueL1;
    lo = mid - half;
    hi = mid + half;
    return true;
}

namespace {
// Derivative slots of a contraction: index-space f and its first and second partials.
enum : int { kF = 0, kFx, kFy, kFz, kFxx, kFxy, kFxz, kFyy, kFyz, kFzz, kDerivCount };
}  // namespace

template <int S>
void ProbeT<S>::contractScalar(const double* cube, const double (&w)[3][3][kRow], int order,
                               double* d) const {
    const double* wx0 = w[0][0]; const double* wy0 = w[0][1]; const double* wz0 = w[0][2];
    if (order == 0) {
        double zy[S];  // contract z, then y, then x
        for (int x = 0; x < S; ++x) {
            double acc = 0.0;
            for (int y = 0; y < S; ++y) {
                const double* c = cube + (x * S + y) * kRow;
                double s = 0.0;
                for (int z = 0; z < S; ++z) s += wz0[z] * c[z];
                acc += wy0[y] * s;
            }
            zy[x] = acc;
        }
        double v = 0.0;
        for (int x = 0; x < S; ++x) v += wx0[x] * zy[x];
        d[kF] = v;
        return;
    }
    const double* wx1 = w[1][0]; const double* wy1 = w[1][1]; const double* wz1 = w[1][2];
    if (order == 1) {
        // z: Z0, Z1 planes; y: Y0Z0, Y1Z0, Y0Z1 lines; x: f, fx, fy, fz
        double y0z0[S], y1z0[S], y0z1[S];
        for (int x = 0; x < S; ++x) {
            double a00 = 0, a10 = 0, a01 = 0;
            for (int y = 0; y < S; ++y) {
                const double* c = cube + (x * S + y) * kRow;
                double z0 = 0, z1 = 0;
                for (int z = 0; z < S; ++z) {
                    z0 += wz0[z] * c[z];
                    z1 += wz1[z] * c[z];
                }
                a00 += wy0[y] * z0;
                a10 += wy1[y] * z0;
                a01 += wy0[y] * z1;
            }
            y0z0[x] = a00; y1z0[x] = a10; y0z1[x] = a01;
        }
        double f = 0, fx = 0, fy = 0, fz = 0;
        for (int x = 0; x < S; ++x) {
            f += wx0[x] * y0z0[x];
            fx += wx1[x] * y0z0[x];
            fy += wx0[x] * y1z0[x];
            fz += wx0[x] * y0z1[x];
        }
        d[kF] = f; d[kFx] = fx; d[kFy] = fy; d[kFz] = fz;
        return;
    }
    const double* wx2 = w[2][0]; const double* wy2 = w[2][1]; const double* wz2 = w[2][2];
    double y0z0[S], y1z0[S], y2z0[S], y0z1[S], y1z1[S], y0z2[S];
    for (int x = 0; x < S; ++x) {
        double a00 = 0, a10 = 0, a20 = 0, a01 = 0, a11 = 0, a02 = 0;
        for (int y = 0; y < S; ++y) {
            const double* c = cube + (x * S + y) * kRow;
            double z0 = 0, z1 = 0, z2 = 0;
            for (int z = 0; z < S; ++z) {
                z0 += wz0[z] * c[z];
                z1 += wz1[z] * c[z];
                z2 += wz2[z] * c[z];
            }
            a00 += wy0[y] * z0;
            a10 += wy1[y] * z0;
            a20 += wy2[y] * z0;
            a01 += wy0[y] * z1;
            a11 += wy1[y] * z1;
            a02 += wy0[y] * z2;
        }
        y0z0[x] = a00; y1z0[x] = a10; y2z0[x] = a20;
        y0z1[x] = a01; y1z1[x] = a11; y0z2[x] = a02;
    }
    double f = 0, fx = 0, fy = 0, fz = 0, fxx = 0, fyy = 0, fzz = 0, fxy = 0, fxz = 0, fyz = 0;
    for (int x = 0; x < S; ++x) {
        f += wx0[x] * y0z0[x];
        fx += wx1[x] * y0z0[x];
        fxx += wx2[x] * y0z0[x];
        fy += wx0[x] * y1z0[x];
        fxy += wx1[x] * y1z0[x];
        fyy += wx0[x] * y2z0[x];
        fz += wx0[x] * y0z1[x];
        fxz += wx1[x] * y0z1[x];
        fyz += wx0[x] * y1z1[x];
        fzz += wx0[x] * y0z2[x];
    }
    d[kF] = f; d[kFx] = fx; d[kFy] = fy; d[kFz] = fz;
    d[kFxx] = fxx; d[kFxy] = fxy; d[kFxz] = fxz; d[kFyy] = fyy; d[kFyz] = fyz; d[kFzz] = fzz;
}

#if CF_PROBE_X86
// The helpers pass __m256d by value; they are always inlined into AVX2 code, so no ABI
// between differently compiled functions is involved.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpsabi"
namespace simd {

#define CF_AVX2 __attribute__((target("avx2,fma"), always_inline)) inline

/// [sum a, sum b, sum c, sum d]
CF_AVX2 __m256d sum4(__m256d a, __m256d b, __m256d c, __m256d d) {
    const __m256d ab = _mm256_hadd_pd(a, b);  // a0+a1, b0+b1, a2+a3, b2+b3
    const __m256d cd = _mm256_hadd_pd(c, d);
    return _mm256_add_pd(_mm256_permute2f128_pd(ab, cd, 0x20), _mm256_permute2f128_pd(ab, cd, 0x31));
}

/// sum_v t[v] * wz[4 v .. 4 v + 4), elementwise: the NV vectors of a z-row folded into one
template <int NV>
CF_AVX2 __m256d fold(const __m256d* t, const double* wz) {
    __m256d p = _mm256_mul_pd(t[0], _mm256_load_pd(wz));
    for (int v = 1; v < NV; ++v) p = _mm256_fmadd_pd(t[v], _mm256_load_pd(wz + 4 * v), p);
    return p;
}

/// The KR weights of one kernel at the three axes' offsets t[0..2], by Horner in vectors:
/// w[a][j] = sum_i c[i][j] t_a^i (the three axes interleaved for instruction-level overlap).
template <int KR>
__attribute__((target("avx2,fma"))) void weights3(const double (*c)[KR], int degree,
                                                  const double* t, double (*w)[KR]) {
    constexpr int NV = KR / 4;
    __m256d acc[3][NV];
    const __m256d tv[3] = {_mm256_set1_pd(t[0]), _mm256_set1_pd(t[1]), _mm256_set1_pd(t[2])};
    for (int a = 0; a < 3; ++a) {
        for (int v = 0; v < NV; ++v) acc[a][v] = _mm256_load_pd(c[degree] + 4 * v);
    }
    for (int i = degree - 1; i >= 0; --i) {
        for (int v = 0; v < NV; ++v) {
            const __m256d ci = _mm256_load_pd(c[i] + 4 * v);
            for (int a = 0; a < 3; ++a) acc[a][v] = _mm256_fmadd_pd(acc[a][v], tv[a], ci);
        }
    }
    for (int a = 0; a < 3; ++a) {
        for (int v = 0; v < NV; ++v) _mm256_store_pd(w[a] + 4 * v, acc[a][v]);
    }
}

/// Contraction x -> y -> z with the z-rows as NV vectors of 4 doubles: x and y weights are
/// broadcast, so every step is a vertical FMA; only the 10 final z dot products reduce across
/// a vector. Multiply-adds in vector instructions for S = 4, Hessian: 48 + 24 + 10.
template <int S, int KR, int ORDER>
__attribute__((target("avx2,fma"))) void contract(const double* cube,
                                                  const double (&w)[3][3][KR], double* d) {
    constexpr int NV = KR / 4;
    const __m256d zero = _mm256_setzero_pd();
    __m256d t00[NV], t10[NV], t20[NV], t01[NV], t11[NV], t02[NV];
    for (int v = 0; v < NV; ++v) t00[v] = t10[v] = t20[v] = t01[v] = t11[v] = t02[v] = zero;
    for (int y = 0; y < S; ++y) {
        __m256d a0[NV], a1[NV], a2[NV];  // x-contracted z-rows of this y
        for (int v = 0; v < NV; ++v) a0[v] = a1[v] = a2[v] = zero;
        for (int x = 0; x < S; ++x) {
            const double* row = cube + (x * S + y) * KR;
            const __m256d b0 = _mm256_set1_pd(w[0][0][x]);  // orders above ORDER: unset
            const __m256d b1 = ORDER >= 1 ? _mm256_set1_pd(w[1][0][x]) : zero;
            const __m256d b2 = ORDER >= 2 ? _mm256_set1_pd(w[2][0][x]) : zero;
            for (int v = 0; v < NV; ++v) {
                const __m256d c = _mm256_load_pd(row + 4 * v);
                a0[v] = _mm256_fmadd_pd(b0, c, a0[v]);
                if constexpr (ORDER >= 1) a1[v] = _mm256_fmadd_pd(b1, c, a1[v]);
                if constexpr (ORDER >= 2) a2[v] = _mm256_fmadd_pd(b2, c, a2[v]);
            }
        }
        const __m256d y0 = _mm256_set1_pd(w[0][1][y]);
        const __m256d y1 = ORDER >= 1 ? _mm256_set1_pd(w[1][1][y]) : zero;
        const __m256d y2 = ORDER >= 2 ? _mm256_set1_pd(w[2][1][y]) : zero;
        for (int v = 0; v < NV; ++v) {
            t00[v] = _mm256_fmadd_pd(y0, a0[v], t00[v]);
            if constexpr (ORDER >= 1) {
                t10[v] = _mm256_fmadd_pd(y0, a1[v], t10[v]);
                t01[v] = _mm256_fmadd_pd(y1, a0[v], t01[v]);
            }
            if constexpr (ORDER >= 2) {
                t20[v] = _mm256_fmadd_pd(y0, a2[v], t20[v]);
                t11[v] = _mm256_fmadd_pd(y1, a1[v], t11[v]);
                t02[v] = _mm256_fmadd_pd(y2, a0[v], t02[v]);
            }
        }
    }
    // z: elementwise products with the z-weights, then 4 horizontal sums at a time
    const double* wz0 = w[0][2];
    const double* wz1 = w[1][2];
    const double* wz2 = w[2][2];
    alignas(32) double r[12];
    if constexpr (ORDER == 0) {
        _mm256_store_pd(r, sum4(fold<NV>(t00, wz0), zero, zero, zero));
        d[kF] = r[0];
    } else if constexpr (ORDER == 1) {
        _mm256_store_pd(r, sum4(fold<NV>(t00, wz0), fold<NV>(t10, wz0), fold<NV>(t01, wz0), fold<NV>(t00, wz1)));
        d[kF] = r[0]; d[kFx] = r[1]; d[kFy] = r[2]; d[kFz] = r[3];
    } else {
        _mm256_store_pd(r, sum4(fold<NV>(t00, wz0), fold<NV>(t10, wz0), fold<NV>(t01, wz0), fold<NV>(t00, wz1)));
        _mm256_store_pd(r + 4, sum4(fold<NV>(t20, wz0), fold<NV>(t11, wz0), fold<NV>(t10, wz1), fold<NV>(t02, wz0)));
        _mm256_store_pd(r + 8, sum4(fold<NV>(t01, wz1), fold<NV>(t00, wz2), zero, zero));
        d[kF] = r[0]; d[kFx] = r[1]; d[kFy] = r[2]; d[kFz] = r[3];
        d[kFxx] = r[4]; d[kFxy] = r[5]; d[kFxz] = r[6]; d[kFyy] = r[7];
        d[kFyz] = r[8]; d[kFzz] = r[9];
    }
}

/// ProbeT::locate of four points at once (lanes from `count` on repeat point 0): the index
/// position as Eigen evaluates J x + offset (the products, then the sums in order, no fused
/// multiply-adds: the same bits), then floor and the cell offsets t; lo = floor - lead.
/// @return the placed lanes as bits (finite and within 1e9 of the origin on every axis)
__attribute__((target("avx2"))) inline unsigned locate4(const Eigen::Matrix3d& J,
                                                        const Eigen::Vector3d& offset,
                                                        const Eigen::Vector3d* const* x,
                                                        int count, int lead, double (&t)[3][4],
                                                        int (&lo)[3][4]) {
    const Eigen::Vector3d* p[4];
    for (int l = 0; l < 4; ++l) p[l] = x[l < count ? l : 0];
    __m256d X[3];
    for (int k = 0; k < 3; ++k) X[k] = _mm256_setr_pd((*p[0])[k], (*p[1])[k], (*p[2])[k], (*p[3])[k]);
    const __m256d far = _mm256_set1_pd(1e9);
    const __m256d magnitude = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffff));
    __m256d inside = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
    for (int a = 0; a < 3; ++a) {
        __m256d xi = _mm256_mul_pd(_mm256_set1_pd(J(a, 0)), X[0]);
        xi = _mm256_add_pd(xi, _mm256_mul_pd(_mm256_set1_pd(J(a, 1)), X[1]));
        xi = _mm256_add_pd(xi, _mm256_mul_pd(_mm256_set1_pd(J(a, 2)), X[2]));
        xi = _mm256_add_pd(xi, _mm256_set1_pd(offset[a]));
        inside = _mm256_and_pd(inside, _mm256_cmp_pd(_mm256_and_pd(xi, magnitude), far, _CMP_LT_OQ));
        const __m128i i0 = _mm256_cvttpd_epi32(_mm256_floor_pd(xi));  // exact where inside
        // t = x - double(i0), as the scalar path (x = -0 gives t = -0 there too)
        _mm256_store_pd(t[a], _mm256_sub_pd(xi, _mm256_cvtepi32_pd(i0)));
        _mm_store_si128(reinterpret_cast<__m128i*>(lo[a]), _mm_sub_epi32(i0, _mm_set1_epi32(lead)));
    }
    return static_cast<unsigned>(_mm256_movemask_pd(inside));
}

#undef CF_AVX2
}  // namespace simd
#pragma GCC diagnostic pop
#endif

template <int S>
void ProbeT<S>::contractAvx2(const double* cube, const double (&w)[3][3][kRow], int order,
                             double* d) const {
#if CF_PROBE_X86
    if constexpr (kRow % 4 == 0) {
        switch (order) {
            case 0: simd::contract<S, kRow, 0>(cube, w, d); return;
            case 1: simd::contract<S, kRow, 1>(cube, w, d); return;
            default: simd::contract<S, kRow, 2>(cube, w, d); return;
        }
    }
#endif
    contractScalar(cube, w, order, d);
}

template <int S>
void ProbeT<S>::contract(const double* cube, const double (&w)[3][3][kRow], int order,
                         double* d) const {
    if (mVectorized) {
        contractAvx2(cube, w, order, d);
    } else {
        contractScalar(cube, w, order, d);
    }
}

template <int S>
bool ProbeT<S>::locate(const Eigen::Vector3d& xIndex, double (&t)[3], openvdb::Coord& lo) {
    constexpr double kFar = 1e9;  // beyond any grid: avoids int overflow in floor()
    if (!(std::abs(xIndex[0]) < kFar && std::abs(xIndex[1]) < kFar && std::abs(xIndex[2]) < kFar)) {
        return false;
    }
    // i0 = floor(x), t = x - i0; sample i0 + j has weight k(t - j), j = -S/2+1 .. S/2.
    for (int a = 0; a < 3; ++a) {
        const int i0 = static_cast<int>(floorToInt(xIndex[a]));
        t[a] = xIndex[a] - i0;  // exact: i0 = floor(x)
        lo[a] = i0 - S / 2 + 1;
    }
    return true;
}

template <int S>
void ProbeT<S>::weightsAt(const double (&t)[3], int maxOrder, double (&w)[3][3][kRow]) const {
    // z-rows padded with zero weights
#if CF_PROBE_X86
    if constexpr (kRow % 4 == 0) {
        if (mVectorized) {
            for (int o = 0; o <= maxOrder; ++o) simd::weights3<kRow>(mTable[o].c, mTable[o].degree, t, w[o]);
            return;
        }
    }
#endif
    for (int o = 0; o <= maxOrder; ++o) {
        for (int a = 0; a < 3; ++a) weights(mTable[o], t[a], w[o][a]);
    }
}

template <int S>
bool ProbeT<S>::indexDerivatives(const Eigen::Vector3d& xIndex, Need need, double* d,
                                 std::uint32_t& flags) {
    double t[3];
    openvdb::Coord lo;
    if (!locate(xIndex, t, lo)) {
        flags = kOutsideBand;
        return false;
    }
    if (lo != mCachedLo) fetch(lo);
    flags = mCubeAllActive ? kProbeOk : kOutsideBand;
    alignas(32) double w[3][3][kRow];
    const int maxOrder = static_cast<int>(need);
    weightsAt(t, maxOrder, w);
    contract(mCubes[mCubeSlot], w, maxOrder, d);
    return true;
}

template <int S>
std::uint32_t ProbeT<S>::toWorld(const double* d, Need need, double* g, double* h,
                                 int stride) const {
    const double fx = d[kFx], fy = d[kFy], fz = d[kFz];
    // chain rule to world: g_w = J^T g_i, H_w = J^T H_i J  (J = d(index)/d(world))
    if (mJDiagonal) {
        // axis-aligned voxels (scale maps, the common case): J diagonal, 9 + 6 multiplies
        const double jx = mJ(0, 0), jy = mJ(1, 1), jz = mJ(2, 2);
        g[0] = jx * fx;
        g[stride] = jy * fy;
        g[2 * stride] = jz * fz;
        if (need == Need::Hessian) {
            h[0] = jx * jx * d[kFxx];
            h[stride] = jx * jy * d[kFxy];
            h[2 * stride] = jx * jz * d[kFxz];
            h[3 * stride] = jy * jy * d[kFyy];
            h[4 * stride] = jy * jz * d[kFyz];
            h[5 * stride] = jz * jz * d[kFzz];
        }
    } else {
        const Eigen::Vector3d gi(fx, fy, fz);
        const Eigen::Vector3d gw = mJ.transpose() * gi;
        for (int i = 0; i < 3; ++i) g[i * stride] = gw[i];
        if (need == Need::Hessian) {
            Eigen::Matrix3d Hi;
            Hi << d[kFxx], d[kFxy], d[kFxz], d[kFxy], d[kFyy], d[kFyz], d[kFxz], d[kFyz], d[kFzz];
            const Eigen::Matrix3d Hw = mJ.transpose() * Hi * mJ;
            h[0] = Hw(0, 0);
            h[stride] = Hw(0, 1);
            h[2 * stride] = Hw(0, 2);
            h[3 * stride] = Hw(1, 1);
            h[4 * stride] = Hw(1, 2);
            h[5 * stride] = Hw(2, 2);
        }
    }
    const double g2 = g[0] * g[0] + g[stride] * g[stride] + g[2 * stride] * g[2 * stride];
    return g2 > mGradientThreshold * mGradientThreshold ? 0u : std::uint32_t(kSmallGradient);
}

template <int S>
Sample ProbeT<S>::atIndex(const Eigen::Vector3d& xIndex, Need need) {
    Sample out;
    double d[kDerivCount];
    if (!indexDerivatives(xIndex, need, d, out.flags)) return out;
    out.value = d[kF];
    if (need == Need::Value) return out;
    double g[3], h[6];
    out.flags |= toWorld(d, need, g, h, 1);
    out.gradient = Eigen::Vector3d(g[0], g[1], g[2]);
    if (need == Need::Hessian) {
        out.hessian << h[0], h[1], h[2], h[1], h[3], h[4], h[2], h[4], h[5];
    }
    return out;
}

template <int S>
Sample ProbeT<S>::atWorld(const Eigen::Vector3d& xWorld, Need need) {
    return atIndex(mJ * xWorld + mIndexOffset, need);
}

template <int S>
void ProbeT<S>::atWorld4(const Eigen::Vector3d* const* xWorld, int count, Need need,
                         SampleBlock& out) {
    // In phases over the points (positions, weights and fetches; contractions; the chain
    // rule), each fetch into a cube slot of its own, so that the core overlaps the points'
    // independent loads and dependency chains instead of finishing one point before the next.
    constexpr int kLanes = SampleBlock::kLanes;
    static_assert(kLanes <= kCubeSlots, "a block's fetches need a cube slot each");
    count = std::clamp(count, 0, kLanes);  // (locate4 reads point 0 for the unused lanes)
    out.count = count;
    if (count == 0) return;
    const int maxOrder = static_cast<int>(need);
    alignas(32) double w[kLanes][3][3][kRow];
    int slot[kLanes];
    bool placed[kLanes];
    alignas(32) double t4[3][kLanes];
    alignas(16) int lo4[3][kLanes];
    unsigned placedBits = 0;
#if CF_PROBE_X86
    if (mVectorized) {
        placedBits = simd::locate4(mJ, mIndexOffset, xWorld, count, S / 2 - 1, t4, lo4);
    } else
#endif
    {
        for (int l = 0; l < count; ++l) {
            double t[3];
            openvdb::Coord lo;
            if (!locate(mJ * *xWorld[l] + mIndexOffset, t, lo)) continue;
            placedBits |= 1u << l;
            for (int a = 0; a < 3; ++a) {
                t4[a][l] = t[a];
                lo4[a][l] = lo[a];
            }
        }
    }
    for (int l = 0; l < count; ++l) {
        placed[l] = (placedBits >> l) & 1u;
        const double t[3] = {t4[0][l], t4[1][l], t4[2][l]};
        const openvdb::Coord lo(lo4[0][l], lo4[1][l], lo4[2][l]);
        if (!placed[l]) {
            out.flags[l] = kOutsideBand;
            continue;
        }
        if (lo != mCachedLo) {
            mCubeSlot = (mCubeSlot + 1) % kCubeSlots;
            fetch(lo);
        }
        slot[l] = mCubeSlot;
        out.flags[l] = mCubeAllActive ? kProbeOk : kOutsideBand;
        weightsAt(t, maxOrder, w[l]);
    }
    double d[kLanes][kDerivCount];
    for (int l = 0; l < count; ++l) {
        if (placed[l]) contract(mCubes[slot[l]], w[l], maxOrder, d[l]);
    }
    for (int l = 0; l < count; ++l) {
        // lanes left unset read as a default Sample (zeros)
        if (!placed[l]) {
            out.value[l] = 0.0;
        } else {
            out.value[l] = d[l][kF];
        }
        if (placed[l] && need != Need::Value) {
            out.flags[l] |= toWorld(d[l], need, &out.gradient[0][l], &out.hessian[0][l], kLanes);
        } else {
            for (auto& c : out.gradient) c[l] = 0.0;
        }
        if (!placed[l] || need != Need::Hessian) {
            for (auto& c : out.hessian) c[l] = 0.0;
        }
    }
}

Sample SampleBlock::sample(int l) const {
    Sample s;
    s.value = value[l];
    s.gradient = Eigen::Vector3d(gradient[0][l], gradient[1][l], gradient[2][l]);
    const double* h = &hessian[0][l];
    constexpr int k = kLanes;
    s.hessian << h[0], h[k], h[2 * k], h[k], h[3 * k], h[4 * k], h[2 * k], h[4 * k], h[5 * k];
    s.flags = flags[l];
    return s;
}

void SampleBlock::set(int l, const Sample& s) {
    value[l] = s.value;
    for (int i = 0; i < 3; ++i) gradient[i][l] = s.gradient[i];
    constexpr int kSym[6][2] = {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}, {2, 2}};
    for (int k = 0; k < 6; ++k) hessian[k][l] = s.hessian(kSym[k][0], kSym[k][1]);
    flags[l] = s.flags;
}

template class ProbeT<2>;
template class ProbeT<4>;
template class ProbeT<6>;
template class ProbeT<8>;

namespace {
using ProbeVariant = std::variant<ProbeT<2>, ProbeT<4>, ProbeT<6>, ProbeT<8>>;
ProbeVariant makeProbe(const openvdb::FloatGrid& grid, const FilterSet& filters) {
    const int s = filters.support();
    if (s <= 2) return ProbeVariant(std::in_place_type<ProbeT<2>>, grid, filters);
    if (s <= 4) return ProbeVariant(std::in_place_type<ProbeT<4>>, grid, filters);
    if (s <= 6) return ProbeVariant(std::in_place_type<ProbeT<6>>, grid, filters);
    if (s <= 8) return ProbeVariant(std::in_place_type<ProbeT<8>>, grid, filters);
    throw ConfigError(detail::concat("filter set '", filters.spec(), "' has support ", s,
                                     "; the probe supports at most 8"));
}
}  // namespace

Probe::Probe(const openvdb::FloatGrid& grid, const FilterSet& filters)
    : mProbe(makeProbe(grid, filters)) {}

int Probe::support() const {
    return std::visit([](const auto& p) { return p.support(); }, mProbe);
}

}  // namespace curvflow::curvature
