// SPDX-License-Identifier: Apache-2.0
/// @file curvature/probe_batch.h
/// @brief Measure many world points in parallel into a packed table (no per-point allocation:
/// a MeasureValues is 296 bytes, a table row only the asked components).
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>

#include <string>
#include <vector>

#include "curvature/measure.h"

namespace curvflow::curvature {

/// @brief Columns of a measure table: the asked measures' components (askedList order,
/// componentCount each), then the flags (as a double).
int tableColumns(const MeasureSet& set);
/// @brief Their names: columnNames of each asked measure, then "flags".
std::vector<std::string> tableColumnNames(const MeasureSet& set);

/// @brief Probe and evaluate `count` world points (TBB, one probe per task of `grain` points);
/// row i of `table` (tableColumns(set) doubles, caller-allocated) gets point i's values.
/// @throw ConfigError as Probe's constructor (before any work)
void measureTable(const openvdb::FloatGrid& grid, const FilterSet& filters, const MeasureSet& set,
                  Inside inside, const Eigen::Vector3d* pointsWorld, std::size_t count,
                  double* table, const Eigen::Vector3d& view = Eigen::Vector3d(0, 0, 1),
                  const EvaluateOptions& options = {}, std::size_t grain = 4096);

}  // namespace curvflow::curvature
