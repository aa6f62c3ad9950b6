// SPDX-License-Identifier: Apache-2.0
/// @file curvature/leaf_table.h
/// @brief A grid's leaves in a flat array over their bounding box: the probe's leaf lookup by
/// an index computation and one load instead of a tree walk.
#pragma once

#include <openvdb/openvdb.h>

#include <cstddef>
#include <cstdint>
#include <vector>

namespace curvflow::curvature {

/// @brief A grid's leaves in a flat array over their bounding box, so that a probe finds the
/// leaf holding a voxel by an index computation and one load instead of a tree walk (on dense
/// volumes each new cell of a sweep meets new leaves, and the walk is a large part of a fetch).
/// Immutable once built: build one per grid and share it among every probe of that grid
/// (ProbeT::setLeafTable; measureTable does). The grid must outlive it and not change.
/// No table is kept (empty()) when the box (with its empty layer, strideX()) would have more
/// than kMaxCells leaf cells, or fewer than one in kMinFill of them hold a leaf (sparse narrow
/// bands of large scenes): probes then walk the tree as without one.
class LeafTable {
public:
    /// A leaf's buffer and value mask.
    struct Entry {
        const float* data = nullptr;  ///< nullptr: no leaf at this cell (tile or background)
        /// the mask's words as bytes (byte 8 x + y: the z-bits of row x, y); nullptr: every
        /// voxel of the leaf is active
        const std::uint8_t* activeBytes = nullptr;
        /// activeBytes, or 64 bytes of 0xFF where that is nullptr (set wherever data is), so
        /// that a mask reads without a branch
        const std::uint8_t* maskBytes = nullptr;
        /// Bit (dx | dy << 1 | dz << 2), dx, dy, dz in {0, 1}: the cell at that offset from
        /// this one holds a leaf (present) / a leaf with every voxel active (dense); bit 0 is
        /// this cell. A footprint's leaves are complete (dense) when the bits of the offsets it
        /// reaches are all set, a test of one byte instead of one per leaf.
        std::uint8_t present = 0, dense = 0;
    };
    static constexpr std::size_t kMaxCells = std::size_t(1) << 20;  ///< 16 MiB of entries
    static constexpr std::size_t kMinFill = 64;

    explicit LeafTable(const openvdb::FloatGrid& grid);
    const openvdb::FloatGrid& grid() const { return *mGrid; }
    bool empty() const { return mEntries.empty(); }
    /// @brief The entry of the leaf whose origin is `origin` (leaf-aligned), or nullptr when
    /// the table has no such cell (outside the box, or no table).
    const Entry* find(const openvdb::Coord& origin) const {
        // in 64 bits: a cell below the box wraps to a huge index, and nothing overflows
        auto cell = [&](int a) {
            return std::uint64_t(std::int64_t(origin[a]) - std::int64_t(mLo[a])) >> 3;
        };
        const std::uint64_t i = cell(0), j = cell(1), k = cell(2);
        if (i >= mDim[0] || j >= mDim[1] || k >= mDim[2]) return nullptr;
        return &mEntries[(std::size_t(i) * mDim[1] + j) * mDim[2] + k];
    }
    /// @brief Entries per leaf step along x and along y (along z: 1). The box ends with a
    /// layer of empty cells past its last leaf on each axis, so that the +x, +y and +z
    /// neighbours of an entry that holds a leaf are entries too (e + strideX() and so on).
    std::size_t strideX() const { return std::size_t(mDim[1]) * mDim[2]; }
    std::size_t strideY() const { return mDim[2]; }

private:
    const openvdb::FloatGrid* mGrid;
    openvdb::Coord mLo{0};
    unsigned mDim[3] = {0, 0, 0};
    std::vector<Entry> mEntries;
};

}  // namespace curvflow::curvature
