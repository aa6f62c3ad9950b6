// SPDX-License-Identifier: Apache-2.0
/// @file levelset/band_layout.h
/// @brief Internal: the flat arrays the normal-map flow (normal_diffusion_flow.cc) works on
/// instead of the tree: every active voxel (FlatBand), and the inner band as rows of eight
/// voxels along z (InnerRows), the one layout of every per-voxel field of the flow.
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
    forEachLeaf((n + kBlock - 1) / kBlock, threaded, [&](std::size_t k) {
        body(k * kBlock, std::min(n, (k + 1) * kBlock));
    });
}

using Neighbours = std::array<std::int32_t, 6>;  ///< -x, +x, -y, +y, -z, +z

/// Every active voxel of phi, flattened in leaf order (within a leaf, by offset). A missing
/// face neighbour is stored as the voxel's own index, so differences need no branches: a
/// difference with oneself is zero, and a one-sided difference is the central formula with
/// weight 1 instead of 1/2. Built once per band topology (after each rebuild of the band).
struct FlatBand {
    BigVector<Neighbours> nb;          ///< face neighbours, own index where inactive
    BigVector<float*> value;           ///< where the voxel's value lives in its leaf buffer
    BigVector<std::int32_t> edge;      ///< voxels with at least one inactive neighbour
    BigVector<float> phi;              ///< the values, loaded at each step (load())
    BigVector<std::uint32_t> slot;     ///< leaf number * 512 + offset in the leaf, per voxel
    BigVector<std::array<std::int32_t, 6>> leafFace;  ///< face-neighbour leaves, -1: none
    std::size_t leafCount = 0;
    openvdb::Index64 activeVoxels = 0;

    std::size_t size() const { return nb.size(); }
    /// Whether this is (still) the band of `grid`: a changed topology changes the counts.
    bool matches(const openvdb::FloatGrid& grid) const {
        return !nb.empty() && grid.tree().leafCount() == leafCount &&
               grid.tree().activeVoxelCount() == activeVoxels;
    }
    void build(openvdb::FloatGrid& grid, bool threaded);
    /// phi from the leaf buffers.
    void load(bool threaded);
};

/// The inner band, the voxels with |phi| < limit, as rows of eight voxels along z (one leaf,
/// one x, one y: lane z is the voxel at leaf offset 64 x + 8 y + z). Every per-voxel field of
/// the flow is stored in this layout, eight floats per row (row r at [8 r, 8 r + 8)), so that
/// a row's neighbours along x and y are whole rows and those along z the row itself shifted
/// by one lane: a kernel reads them with vector loads, no gathers.
///
/// The rows are those holding an inner voxel, in FlatBand order, so the inner voxels in row
/// order and lane order are in FlatBand order (their rank there is their "inner index").
/// Row 0 is an empty row (no lanes): the neighbour of every row whose neighbour row holds no
/// inner voxel. Lanes that are not inner voxels hold finite values (zeros, as the kernels
/// write them) and are never used as neighbours: a kernel masks them or weighs them by +0.
struct InnerRows {
    BigVector<std::uint8_t> lanes;  ///< per row: bit z set where lane z is an inner voxel
    BigVector<std::int32_t> first;  ///< per row: inner index of its first inner voxel
    /// per lane: the FlatBand index of the voxel there; in lanes that are not inner voxels,
    /// one of the row's voxels (a valid index, so that a kernel may gather without branches)
    BigVector<std::int32_t> voxel;
    /// per row: the rows holding its -x, +x, -y, +y neighbours (the same lanes) and the -z,
    /// +z rows (the rows continuing it into the leaves below and above in z); 0: none
    std::array<BigVector<std::int32_t>, 6> nb;
    std::size_t count = 0;  ///< inner voxels

    std::size_t rows() const { return lanes.size(); }
    /// Select the inner band |phi| < limit of `band` (phi loaded) and build its rows.
    void select(const FlatBand& band, float limit, bool threaded);
    /// The row holding inner voxel k (k < count).
    std::size_t rowOf(std::size_t k) const {
        return std::size_t(std::upper_bound(first.begin() + 1, first.end(), std::int32_t(k)) -
                           first.begin()) - 1;
    }

private:
    BigVector<std::int32_t> mInner;     ///< scratch: FlatBand indices of the inner voxels
    /// scratch: leaf * 64 + x * 8 + y -> row, 0: none (all 0 between builds: only the keys of
    /// the rows are set, and reset at the end, so no band-sized clear per selection)
    BigVector<std::int32_t> mRowOfKey;
};

}  // namespace curvflow::levelset::detail
