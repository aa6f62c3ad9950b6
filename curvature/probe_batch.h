// SPDX-License-Identifier: Apache-2.0
/// @file curvature/probe_batch.h
/// @brief Measure many world points in parallel into a packed table (no per-point allocation:
/// a MeasureValues is 296 bytes, a table row only the asked components).
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

#include "curvature/measure.h"
#include "curvature/util/big_buffer.h"

namespace curvflow::curvature {

/// @brief Columns of a measure table: the asked measures' components (askedList order,
/// componentCount each), then the flags (as a double).
int tableColumns(const MeasureSet& set);
/// @brief Their names: columnNames of each asked measure, then "flags".
std::vector<std::string> tableColumnNames(const MeasureSet& set);

/// @brief Probe and evaluate `count` world points (TBB, one probe per task of `grain` points);
/// row i of `table` (tableColumns(set) doubles, caller-allocated) gets point i's values.
/// With `sortForLocality` (the default) a batch of at least kLocalitySortMin points that is not
/// alreadyCoherent() is probed in the Morton order of its index-space cells (localityOrder()),
/// as a ray tracer sorts rays:
/// points sharing a cell share one footprint fetch and neighbours share leaves and cache
/// lines. The table is the same either way, bit for bit; only the time differs.
/// @throw ConfigError as Probe's constructor (before any work)
void measureTable(const openvdb::FloatGrid& grid, const FilterSet& filters, const MeasureSet& set,
                  Inside inside, const Eigen::Vector3d* pointsWorld, std::size_t count,
                  double* table, const Eigen::Vector3d& view = Eigen::Vector3d(0, 0, 1),
                  const EvaluateOptions& options = {}, std::size_t grain = 4096,
                  bool sortForLocality = true);

/// Smallest batch measureTable reorders (below it the sort costs more than it saves).
constexpr std::size_t kLocalitySortMin = 4096;

/// @brief A permutation of point indices: operator[](k) is the k-th point to visit.
class LocalityOrder {
public:
    LocalityOrder() = default;
    explicit LocalityOrder(BigBuffer<std::uint64_t> keyed) : mKeyed(std::move(keyed)) {}
    std::size_t size() const { return mKeyed.size(); }
    bool empty() const { return mKeyed.size() == 0; }
    std::uint32_t operator[](std::size_t k) const { return static_cast<std::uint32_t>(mKeyed[k]); }

private:
    BigBuffer<std::uint64_t> mKeyed;  // sorted key << 32 | index
};

/// @brief Whether the points are already coherent, so that sorting them would cost more than
/// it saves. Of up to 1024 evenly spread consecutive pairs, either at least half lie in one
/// 8^3 block of cells (one leaf), or at least 90 % are in ascending raster order of their
/// index-space cells ((z, y, x) or (x, y, z) lexicographic) and 8 planes of that sweep (of the
/// points' extent) take at most 4 MB of floats. Random points in any volume larger than a few
/// leaves are not coherent; points along rays, band voxels and cell-sorted lists are.
bool alreadyCoherent(const Eigen::Matrix3d& J, const Eigen::Vector3d& offset,
                     const Eigen::Vector3d* pointsWorld, std::size_t count);

/// @brief The permutation that visits world points in the Morton (Z-order) order of the
/// index-space cells holding them, under index = J world + offset: a stable LSD radix sort
/// on at most 3 x 10 key bits (wider extents are ordered by blocks of 2^k cells), O(count),
/// no comparisons. Cells are interleaved from a leaf-aligned origin, so each 8^3 leaf's points
/// are contiguous. The origin and width come from the cells of every 16th point (points
/// 0, 16, 32, ...): origin = their lowest cell rounded down to a multiple of 8, width = the
/// next power of two above the extent; a cell outside is clamped into that box (its place
/// in the order is then approximate). Points that are not finite or absurdly far go last,
/// in their given order.
/// @throw ConfigError for 2^32 or more points
LocalityOrder localityOrder(const Eigen::Matrix3d& J, const Eigen::Vector3d& offset,
                            const Eigen::Vector3d* pointsWorld, std::size_t count);

}  // namespace curvflow::curvature
