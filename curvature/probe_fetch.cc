// SPDX-License-Identifier: Apache-2.0
/// @file curvature/probe_fetch.cc
/// @brief The footprint fetch: leaf slots, the table path, and the row copies as lane kernels
/// instantiated plainly and for AVX2 (the same cube either way: floats are moved and widened
/// to doubles, nothing is computed, so no floating-point flag matters here; the file is in
/// curvflow_exact_fp only because every lanes.h source is).
#include "curvature/probe_fetch.h"

#include <algorithm>
#include <cmath>
#include <type_traits>

#include "curvature/util/lanes.h"

namespace curvflow::curvature::probe_detail {

namespace {

using LeafT = openvdb::FloatTree::LeafNodeType;
static_assert(LeafT::LOG2DIM == 3, "the fetch assumes 8^3 leaves");

/// The lane constants of the row copies of one fetch (the same for every row).
struct RowLanes {
    simd::I8 fromA;  ///< source lane j: from the first leaf's row where j >= z0
    simd::I8 perm;   ///< lane l <- source lane (z0 + l) & 7
    simd::I8 inS;    ///< lanes below S (the others are the row's padding)
};
template <int S>
CURVFLOW_INLINE RowLanes rowLanes(int z0) {
    const simd::I8 lane = {0, 1, 2, 3, 4, 5, 6, 7};
    const simd::I8 z = {z0, z0, z0, z0, z0, z0, z0, z0};
    const simd::I8 s = {S, S, S, S, S, S, S, S};
    return {lane >= z, (lane + z) & 7, lane < s};
}

/// One z-row of a footprint as KR doubles: lane l < S is voxel z0 + l of the row that starts
/// in the leaf row `a` (8 floats) and continues in `b`, the next leaf's row along z (Cross:
/// z0 + S > 8; otherwise b is not read); lanes from S on are 0 (the cube's padding).
template <class Isa, int S, int KR, bool Cross>
CURVFLOW_INLINE void convertRow(double* dst, const float* a, const float* b, int z0,
                                const RowLanes& lanes) {
    using namespace simd;
    if constexpr (KR == 2) {  // S = 2: two scalars
        dst[0] = a[z0];
        dst[1] = Cross ? b[0] : a[z0 + 1];
    } else if constexpr (KR == 4 && !Cross) {  // z0 + 4 <= 8: four floats of a
        store(dst, toDoubleFor<Isa>(loadF4(a + z0)));
    } else {
        const F8 ra = loadF8(a);
        const F8 source = Cross ? blend<Isa>(lanes.fromA, ra, loadF8(b)) : ra;
        F8 v = permute(source, lanes.perm);
        if constexpr (KR == 8 && S < 8) v = keep(lanes.inS, v);
        store(dst, toDoubleFor<Isa>(low4(v)));
        if constexpr (KR == 8) store(dst + 4, toDoubleFor<Isa>(high4(v)));
    }
}

/// The S x S z-rows of a footprint through the leaf slots, NZ voxels of each from the first
/// leaf along z and S - NZ from the next; @return whether every voxel copied is active
/// (checked only with checkMasks: the caller knows when every slot is dense).
template <class Isa, int S, int NZ>
CURVFLOW_INLINE bool slotRowsKernel(double* cube, const openvdb::Coord& lo,
                                    const LeafSlot* const (&slots)[2][2][2], bool checkMasks) {
    constexpr int KR = rowLength(S);
    constexpr bool kCross = NZ < S;
    const int bx = lo[0] & 7, by = lo[1] & 7;
    const int z0 = kCross ? 8 - NZ : lo[2] & 7;  // z0 + NZ <= 8
    const RowLanes lanes = rowLanes<S>(z0);
    constexpr unsigned kBitsA = (1u << NZ) - 1u, kBitsB = (1u << (S - NZ)) - 1u;
    bool allActive = true;
    for (int x = 0; x < S; ++x) {
        const int ix = (bx + x) >> 3, lx = (bx + x) & 7;
        for (int y = 0; y < S; ++y) {
            const int iy = (by + y) >> 3, ly = (by + y) & 7;
            const unsigned row = static_cast<unsigned>((lx << 3) | ly);  // leaf row (lx, ly)
            double* dst = cube + (x * S + y) * KR;
            const LeafSlot& a = *slots[ix][iy][0];
            const float* ra = a.data ? a.data + (row << 3) : a.tileRow;
            if constexpr (kCross) {
                const LeafSlot& b = *slots[ix][iy][1];
                const float* rb = b.data ? b.data + (row << 3) : b.tileRow;
                convertRow<Isa, S, KR, true>(dst, ra, rb, z0, lanes);
                if (checkMasks) {
                    const unsigned ma = a.activeBytes ? a.activeBytes[row] : a.tileActive;
                    const unsigned mb = b.activeBytes ? b.activeBytes[row] : b.tileActive;
                    allActive &= ((ma >> z0) & kBitsA) == kBitsA && (mb & kBitsB) == kBitsB;
                }
            } else {
                convertRow<Isa, S, KR, false>(dst, ra, ra, z0, lanes);
                if (checkMasks) {
                    const unsigned ma = a.activeBytes ? a.activeBytes[row] : a.tileActive;
                    allActive &= ((ma >> z0) & kBitsA) == kBitsA;
                }
            }
        }
    }
    return allActive;
}

/// slotRowsKernel for nz = min(S, 8 - z0), a template argument: fixed-length row copies, one
/// branch per fetch, not per row.
template <class Isa, int S>
CURVFLOW_INLINE bool slotRows(double* cube, const openvdb::Coord& lo,
                              const LeafSlot* const (&slots)[2][2][2], bool checkMasks, int nz) {
    switch (nz) {
        case 1: return slotRowsKernel<Isa, S, 1>(cube, lo, slots, checkMasks);
        case 2: return slotRowsKernel<Isa, S, (S >= 2 ? 2 : 1)>(cube, lo, slots, checkMasks);
        case 3: return slotRowsKernel<Isa, S, (S >= 3 ? 3 : 1)>(cube, lo, slots, checkMasks);
        case 4: return slotRowsKernel<Isa, S, (S >= 4 ? 4 : 1)>(cube, lo, slots, checkMasks);
        case 5: return slotRowsKernel<Isa, S, (S >= 5 ? 5 : 1)>(cube, lo, slots, checkMasks);
        case 6: return slotRowsKernel<Isa, S, (S >= 6 ? 6 : 1)>(cube, lo, slots, checkMasks);
        case 7: return slotRowsKernel<Isa, S, (S >= 7 ? 7 : 1)>(cube, lo, slots, checkMasks);
        default: return slotRowsKernel<Isa, S, (S >= 8 ? 8 : 1)>(cube, lo, slots, checkMasks);
    }
}

/// The S x S z-rows of a footprint whose first leaf is e0 (the leaf at +x is e0 + sx, at +y
/// e0 + sy, at +z e0 + 1; sx or sy 0 along an axis the footprint does not cross);
/// @return the active bits of the rows, ANDed (bit z: voxel z of every row is active).
/// CrossZ: the rows run into the next leaf along z (for a raster-sorted list the same from
/// one probe to the next, so the branch predicts well). Dense: every leaf reached is all
/// active, and the masks are not read.
template <class Isa, int S, bool Dense, bool CrossZ>
CURVFLOW_INLINE unsigned tableRowsKernel(double* cube, const LeafTable::Entry* e0, std::size_t sx,
                                         std::size_t sy, int bx, int by, int z0) {
    constexpr int KR = rowLength(S);
    const RowLanes lanes = rowLanes<S>(z0);
    unsigned active = ~0u;
    for (int x = 0; x < S; ++x) {
        const int lx = (bx + x) & 7;
        const LeafTable::Entry* ex = e0 + std::size_t((bx + x) >> 3) * sx;
        for (int y = 0; y < S; ++y) {
            const int ly = (by + y) & 7;
            const LeafTable::Entry& ea = ex[std::size_t((by + y) >> 3) * sy];
            const LeafTable::Entry& eb = (&ea)[CrossZ ? 1 : 0];
            const unsigned row = unsigned((lx << 3) | ly);
            convertRow<Isa, S, KR, CrossZ>(cube + (x * S + y) * KR, ea.data + (row << 3),
                                           eb.data + (row << 3), z0, lanes);
            if constexpr (!Dense) {
                // without CrossZ, eb is ea and the bits it adds lie at z >= 8 - z0 >= S
                active &= (unsigned(ea.maskBytes[row]) >> z0) |
                          (unsigned(eb.maskBytes[row]) << (8 - z0));
            }
        }
    }
    return active;
}

// The two instantiations of each kernel; the plain one out of line like the AVX2 one, so
// that the caller stays small.
template <int S>
__attribute__((noinline)) bool slotRowsPlain(double* cube, const openvdb::Coord& lo, const LeafSlot* const (&slots)[2][2][2],
                   bool checkMasks, int nz) {
    return slotRows<simd::Plain, S>(cube, lo, slots, checkMasks, nz);
}
template <int S, bool Dense, bool CrossZ>
__attribute__((noinline)) unsigned tableRowsPlain(double* cube, const LeafTable::Entry* e0, std::size_t sx, std::size_t sy,
                        int bx, int by, int z0) {
    return tableRowsKernel<simd::Plain, S, Dense, CrossZ>(cube, e0, sx, sy, bx, by, z0);
}
#if CURVFLOW_X86
template <int S>
CURVFLOW_TARGET_AVX2 bool slotRowsAvx2(double* cube, const openvdb::Coord& lo,
                                       const LeafSlot* const (&slots)[2][2][2], bool checkMasks,
                                       int nz) {
    return slotRows<simd::Avx2, S>(cube, lo, slots, checkMasks, nz);
}
template <int S, bool Dense, bool CrossZ>
CURVFLOW_TARGET_AVX2 unsigned tableRowsAvx2(double* cube, const LeafTable::Entry* e0,
                                            std::size_t sx, std::size_t sy, int bx, int by,
                                            int z0) {
    return tableRowsKernel<simd::Avx2, S, Dense, CrossZ>(cube, e0, sx, sy, bx, by, z0);
}
#endif

}  // namespace

template <int S>
FootprintCache<S>::FootprintCache(const openvdb::FloatGrid& grid, simd::Isa isa)
    : mAccessor(grid.getConstAccessor()), mAvx2(isa == simd::Isa::Avx2) {
    for (auto& cube : mCubes) {
        for (double& c : cube) c = 0.0;  // the z-padding stays 0 for good
    }
}

template <int S>
void FootprintCache<S>::setLeafTable(const LeafTable* table) {
    mLeafTable = table && !table->empty() ? table : nullptr;
    for (LeafSlot& slot : mLeafSlots) slot.valid = false;
    mCachedLo = openvdb::Coord(std::numeric_limits<int>::max());
}

template <int S>
void FootprintCache<S>::fillSlot(LeafSlot& slot, const openvdb::Coord& origin) {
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
bool FootprintCache<S>::fetchFromTable(const openvdb::Coord& lo) {
    const LeafTable::Entry* e0 = mLeafTable->find(lo & ~7);
    if (!e0) return false;
    const int bx = lo[0] & 7, by = lo[1] & 7, z0 = lo[2] & 7;
    const bool cx = bx + S > 8, cy = by + S > 8, cz = z0 + S > 8;  // crosses into the next leaf
    // the offsets (dx | dy << 1 | dz << 2) of the leaves a footprint crossing `c` reaches
    static constexpr std::uint8_t kReached[8] = {0x01, 0x03, 0x05, 0x0F, 0x11, 0x33, 0x55, 0xFF};
    const unsigned reached = kReached[unsigned(cx) | unsigned(cy) << 1 | unsigned(cz) << 2];
    // a tile, the background or a cell past the table: the general path
    if ((e0->present & reached) != reached) return false;
    const bool dense = (e0->dense & reached) == reached;
    // e0 holds a leaf, so it is not in the empty layer past the box's last leaves, and e0
    // plus any of these strides is still an entry of the table
    // (masks, not branches: cx and cy are as good as random from one probe to the next)
    const std::size_t sx = mLeafTable->strideX() & (std::size_t(0) - std::size_t(cx)),
                      sy = mLeafTable->strideY() & (std::size_t(0) - std::size_t(cy));
    double* cube = mCubes[mSlot];
    // one function per (dense, cz): each a short loop nest without a branch on them
    auto rows = [&](auto denseConstant, auto czConstant) {
        constexpr bool kDense = decltype(denseConstant)::value, kCz = decltype(czConstant)::value;
#if CURVFLOW_X86
        if (mAvx2) return tableRowsAvx2<S, kDense, kCz>(cube, e0, sx, sy, bx, by, z0);
#endif
        return tableRowsPlain<S, kDense, kCz>(cube, e0, sx, sy, bx, by, z0);
    };
    using std::false_type, std::true_type;
    const unsigned active =
        cz ? (dense ? rows(true_type(), true_type()) : rows(false_type(), true_type()))
           : (dense ? rows(true_type(), false_type()) : rows(false_type(), false_type()));
    constexpr unsigned kFull = (1u << S) - 1u;
    ++mFetches;
    ++mTableFetches;
    mAllActive = (active & kFull) == kFull;
    mRangeValid = false;
    mCachedLo = lo;
    return true;
}

template <int S>
void FootprintCache<S>::fetch(const openvdb::Coord& lo) {
    constexpr int kDim = LeafT::DIM;  // 8
    static_assert(S <= kDim, "footprint wider than a leaf");
    if (mLeafTable && fetchFromTable(lo)) return;
    ++mFetches;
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
    double* cube = mCubes[mSlot];
#if CURVFLOW_X86
    if (mAvx2) {
        mAllActive = slotRowsAvx2<S>(cube, lo, slots, !dense, nz);
    } else
#endif
    {
        mAllActive = slotRowsPlain<S>(cube, lo, slots, !dense, nz);
    }
    mRangeValid = false;
    mCachedLo = lo;
}

template <int S>
bool FootprintCache<S>::range(double& lo, double& hi) {
    if (!mRangeValid) {
        const double* cube = mCubes[mSlot];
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
        mMin = m;
        mMax = M;
        mHasNaN = nan;
        mRangeValid = true;
    }
    lo = mMin;
    hi = mMax;
    return !mHasNaN;
}

template class FootprintCache<2>;
template class FootprintCache<4>;
template class FootprintCache<6>;
template class FootprintCache<8>;

}  // namespace curvflow::curvature::probe_detail
