// SPDX-License-Identifier: Apache-2.0
/// @file curvature/probe_fetch.h
/// @brief Internal to the probe (curvature/probe.h holds one as a member): the S^3 footprint
/// of a probe point, fetched from the grid's leaf buffers as doubles once per lattice cell.
///
/// A footprint [lo, lo + S)^3 meets at most two leaves along each axis. It is copied into a
/// cube of S x S z-rows ([x][y][z], z fastest: the leaf buffer's order), each row padded with
/// zeros to kRow doubles so that the contraction runs over whole 4-double lanes. Leaves are
/// found through the LeafTable when the probe has one and the footprint's leaves are all in
/// it (one index computation, no branch on the footprint's shape), else through the tree
/// (leaf slots cached by leaf parity; tiles and the background read as constant rows).
/// The row copies are lane kernels (curvature/util/lanes.h) instantiated plainly and for
/// AVX2; they move and widen floats, which is exact, so both give the same cube.
#pragma once

#include <openvdb/openvdb.h>

#include <cstdint>
#include <limits>

#include "curvature/leaf_table.h"
#include "curvature/util/simd.h"

namespace curvflow::curvature::probe_detail {

/// Doubles per z-row of a cached footprint: S rounded up to whole 4-double lanes (S = 2 stays
/// 2, a row too short for a lane). The padding holds zeros, and so do the z-weights there.
constexpr int rowLength(int S) { return S <= 2 ? S : (S + 3) / 4 * 4; }

/// The leaf holding a voxel, or the tile/background value there. A leaf's z-run of row
/// (lx, ly) starts at data + ((lx << 6) | (ly << 3)), and its active bits are byte
/// (lx << 3 | ly) of activeBytes (nullptr: all active); a tile (data nullptr) reads as its
/// one row tileRow, with the mask byte tileActive, for every (lx, ly).
struct LeafSlot {
    openvdb::Coord origin;
    const float* data = nullptr;
    const std::uint8_t* activeBytes = nullptr;
    bool dense = false, valid = false;  // dense: every voxel active
    float tileRow[8] = {};
    std::uint8_t tileActive = 0;
};

/// @brief The footprint cache of a ProbeT<S>: kSlots cubes, the last one fetched current.
/// Not thread-safe (it owns a ValueAccessor); the grid must not change while it is in use.
template <int S>
class FootprintCache {
public:
    static constexpr int kRow = rowLength(S);
    static constexpr int kSlots = 4;

    /// @param isa the row copies' instantiation (the probe's)
    FootprintCache(const openvdb::FloatGrid& grid, simd::Isa isa);

    /// Find leaves in `table` (nullptr: walk the tree); forgets every cached footprint.
    void setLeafTable(const LeafTable* table);
    /// Make the footprint whose first voxel is lo the current cube: fetched into the current
    /// slot unless it is the current cube already.
    void load(const openvdb::Coord& lo) {
        if (lo != mCachedLo) fetch(lo);
    }
    /// load() into the next slot: the cubes of up to kSlots points stay side by side, so that
    /// a block of points fetches all its footprints before it contracts any (atWorld4).
    void loadAside(const openvdb::Coord& lo) {
        if (lo == mCachedLo) return;
        mSlot = (mSlot + 1) % kSlots;
        fetch(lo);
    }
    int slot() const { return mSlot; }
    const double* cube(int slot) const { return mCubes[slot]; }
    const double* cube() const { return mCubes[mSlot]; }
    /// Whether every voxel of the current cube's footprint is active.
    bool allActive() const { return mAllActive; }
    /// The smallest and largest voxel value of the current cube (not its padding).
    /// @return false when the footprint holds a NaN
    bool range(double& lo, double& hi);

    std::uint64_t fetchCount() const { return mFetches; }
    std::uint64_t tableFetchCount() const { return mTableFetches; }

private:
    /// Cached by leaf-index parity: the up to 8 leaves of one footprint never collide.
    /// `origin` must be leaf-aligned. The hit is inline; a miss calls fillSlot.
    const LeafSlot& leafSlot(const openvdb::Coord& origin) {
        const int k = ((origin[0] >> 3) & 1) | (((origin[1] >> 3) & 1) << 1) |
                      (((origin[2] >> 3) & 1) << 2);
        LeafSlot& slot = mLeafSlots[k];
        if (slot.valid && slot.origin == origin) return slot;
        fillSlot(slot, origin);
        return slot;
    }
    void fillSlot(LeafSlot& slot, const openvdb::Coord& origin);
    void fetch(const openvdb::Coord& lo);
    /// fetch() from the leaf table. @return false, having fetched nothing, where the table
    /// does not hold every leaf of the footprint (a tile, the background, outside the table)
    bool fetchFromTable(const openvdb::Coord& lo);

    openvdb::FloatGrid::ConstAccessor mAccessor;
    const LeafTable* mLeafTable = nullptr;
    bool mAvx2 = false;
    LeafSlot mLeafSlots[8];
    openvdb::Coord mCachedLo{std::numeric_limits<int>::max()};
    int mSlot = 0;
    bool mAllActive = true;
    bool mRangeValid = false;  // mMin/mMax/mHasNaN describe the current cube
    bool mHasNaN = false;
    double mMin = 0.0, mMax = 0.0;
    std::uint64_t mFetches = 0, mTableFetches = 0;
    alignas(32) double mCubes[kSlots][S * S * kRow];
};

extern template class FootprintCache<2>;
extern template class FootprintCache<4>;
extern template class FootprintCache<6>;
extern template class FootprintCache<8>;

}  // namespace curvflow::curvature::probe_detail
