// SPDX-License-Identifier: Apache-2.0
/// @file levelset/band_layout.h
/// @brief Internal: the layout the normal-map flow (normal_diffusion_flow.cc) works on
/// instead of the tree: the band as rows of eight voxels along z (BandRows), the inner band
/// as lane masks on those rows (InnerBand). Every per-voxel field of the flow is stored in
/// this one layout, eight floats per row.
#pragma once

#include <openvdb/openvdb.h>

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>

#include "curvature/util/big_buffer.h"
#include "levelset/band_update.h"

namespace curvflow::levelset::detail {

/// The block size of forEachBlock. Fixed, so that sums taken per block (the refit's change
/// statistics) and added in block order do not depend on the thread count.
constexpr std::size_t kBlock = 2048;

/// Run body(begin, end) over the blocks [k kBlock, (k + 1) kBlock) of [0, n).
template <class BodyT>
void forEachBlock(std::size_t n, bool threaded, const BodyT& body) {
    forEachLeaf((n + kBlock - 1) / kBlock, threaded,
                [&](std::size_t k) { body(k * kBlock, std::min(n, (k + 1) * kBlock)); });
}

/// The band, every active voxel of phi, as rows of eight voxels along z: one leaf, one x, one
/// y, lane z the voxel at leaf offset 64 x + 8 y + z, so that a row is eight consecutive
/// floats of its leaf buffer. The rows are those holding an active voxel, in leaf order and
/// by x and y within a leaf, so that the voxels in row and lane order are in leaf order.
///
/// A field on the band is an array of eight floats per row (row r at [8 r, 8 r + 8)). A
/// row's neighbours along x and y are whole rows (the same lanes) and those along z the row
/// itself shifted by one lane, the ends continued by the rows below and above: a kernel reads
/// them with vector loads, no gathers. Row 0 is an empty row (no active lanes, zero values):
/// the neighbour of every row whose neighbour row holds no active voxel. Built once per band
/// topology (after each rebuild of the band); a renormalisation in place keeps the leaf
/// buffers, so the rows stay valid.
struct BandRows {
    BigVector<float*> data;          ///< per row: its eight values in the leaf buffer
    BigVector<std::uint8_t> active;  ///< per row: bit z set where lane z is an active voxel
    /// per row: the rows holding its -x, +x, -y, +y neighbours (the same lanes) and its -z,
    /// +z rows (the rows continuing it into the leaves below and above in z); 0: none
    std::array<BigVector<std::int32_t>, 6> nb;
    BigVector<std::int32_t> edgeRows;  ///< the rows with an edge voxel (an inactive neighbour)
    BigVector<std::uint8_t> edge;      ///< per edge row: bit z set where lane z is one
    std::size_t leafCount = 0;
    openvdb::Index64 activeVoxels = 0;

    std::size_t rows() const { return active.size(); }
    /// Whether these are (still) the rows of `grid`: a changed topology changes the counts.
    bool matches(const openvdb::FloatGrid& grid) const {
        return !active.empty() && grid.tree().leafCount() == leafCount &&
               grid.tree().activeVoxelCount() == activeVoxels;
    }
    void build(openvdb::FloatGrid& grid, bool threaded);
    /// phi from the leaf buffers into a field on the rows (inactive lanes: their values in
    /// the leaf, +-background).
    void load(float* phi, bool threaded) const;

private:
    BigVector<std::int32_t> mRowOfKey;  ///< scratch of build(): leaf * 64 + x * 8 + y -> row
};

/// The inner band, the active voxels with |phi| < limit, as lane masks on the band's rows,
/// with the list of the rows that hold one. The inner voxels in row and lane order are in
/// leaf order; their rank in that order is their "inner index".
struct InnerBand {
    BigVector<std::uint8_t> lanes;  ///< per band row: bit z set where lane z is an inner voxel
    BigVector<std::int32_t> rows;   ///< the band rows holding an inner voxel, in order
    BigVector<std::int32_t> first;  ///< per entry of `rows`: the inner index of its first one
    std::size_t count = 0;          ///< inner voxels

    /// Select |phi| < limit among the active voxels (phi: a field on `band`'s rows).
    void select(const BandRows& band, const float* phi, float limit, bool threaded);
    /// The entry of `rows` holding inner voxel k (k < count).
    std::size_t entryOf(std::size_t k) const {
        const auto after = std::upper_bound(first.begin(), first.end(), std::int32_t(k));
        return std::size_t(after - first.begin()) - 1;
    }
};

}  // namespace curvflow::levelset::detail
