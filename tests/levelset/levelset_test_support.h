// SPDX-License-Identifier: Apache-2.0
/// @file tests/levelset/levelset_test_support.h
/// @brief Measurements of level sets shared by the level-set tests: the interface's mean
/// radius, the band's nearest edge, and bit-for-bit comparisons of grids and statistics.
#pragma once

#include <openvdb/openvdb.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstring>

#include "levelset/evolver.h"

namespace curvflow::levelset::test {

/// The zero crossing near interface voxel `ijk` (|phi| < dx): the voxel projected onto phi = 0
/// along the central-difference gradient, world units.
template <class AccT>
openvdb::Vec3d projectToInterface(const openvdb::FloatGrid& phi, AccT& acc,
                                  const openvdb::Coord& ijk, float value) {
    const double dx = phi.voxelSize()[0];
    openvdb::Vec3d g;
    for (int a = 0; a < 3; ++a) {
        openvdb::Coord p = ijk, m = ijk;
        p[a] += 1;
        m[a] -= 1;
        g[a] = (acc.getValue(p) - acc.getValue(m)) / (2.0 * dx);
    }
    return phi.indexToWorld(ijk) - g * (double(value) / g.lengthSqr());
}

/// Mean distance from the origin of the zero crossing (interface voxels projected onto
/// phi = 0 with the central-difference gradient), world units.
inline double meanRadius(const openvdb::FloatGrid& phi) {
    const double dx = phi.voxelSize()[0];
    auto acc = phi.getConstAccessor();
    double sum = 0.0;
    std::size_t n = 0;
    for (auto it = phi.cbeginValueOn(); it; ++it) {
        if (!(std::abs(*it) < dx)) continue;
        sum += projectToInterface(phi, acc, it.getCoord(), *it).length();
        ++n;
    }
    return n ? sum / double(n) : 0.0;
}

/// min |phi| (voxels) over the band's edge: active voxels with an inactive face neighbour.
inline double nearestEdgeVoxel(const openvdb::FloatGrid& g) {
    auto acc = g.getConstAccessor();
    const double dx = g.voxelSize()[0];
    double nearest = 1e9;
    for (auto it = g.cbeginValueOn(); it; ++it) {
        bool edge = false;
        for (int a = 0; a < 3; ++a) {
            for (int s : {-1, 1}) {
                openvdb::Coord q = it.getCoord();
                q[a] += s;
                edge = edge || !acc.isValueOn(q);
            }
        }
        if (edge) nearest = std::min(nearest, std::abs(double(*it)) / dx);
    }
    return nearest;
}

/// Number of active voxels whose values differ between two level sets (numerically: +0 and
/// -0 are equal), or more than all of them when the active voxel counts differ.
inline std::size_t differingVoxels(const openvdb::FloatGrid& a, const openvdb::FloatGrid& b) {
    if (a.activeVoxelCount() != b.activeVoxelCount()) return a.activeVoxelCount() + 1;
    auto acc = b.getConstAccessor();
    std::size_t differ = 0;
    for (auto it = a.cbeginValueOn(); it; ++it) {
        float v;
        differ += !acc.probeValue(it.getCoord(), v) || v != *it;
    }
    return differ;
}

/// Number of voxels whose bits differ (active or not, in every leaf of either grid), or more
/// than all of them when the topologies differ.
inline std::size_t differingBits(const openvdb::FloatGrid& a, const openvdb::FloatGrid& b) {
    if (!a.tree().hasSameTopology(b.tree())) return a.activeVoxelCount() + 1;
    auto acc = b.getConstAccessor();
    std::size_t differ = 0;
    for (auto leaf = a.tree().cbeginLeaf(); leaf; ++leaf) {
        const auto* other = acc.probeConstLeaf(leaf->origin());
        if (!other) return a.activeVoxelCount() + 1;
        for (openvdb::Index i = 0; i < leaf->SIZE; ++i) {
            const float x = leaf->getValue(i), y = other->getValue(i);
            differ += std::memcmp(&x, &y, sizeof x) != 0;
        }
    }
    return differ;
}

/// Whether two doubles have the same bits.
inline bool sameBits(double x, double y) { return std::memcmp(&x, &y, sizeof x) == 0; }

/// Whether two iterations' statistics are bit for bit the same (timings aside).
inline bool sameStats(const StepStats& a, const StepStats& b) {
    return a.iteration == b.iteration && sameBits(a.time, b.time) && sameBits(a.dt, b.dt) &&
           sameBits(a.rmsChangeVoxels, b.rmsChangeVoxels) &&
           sameBits(a.maxChangeVoxels, b.maxChangeVoxels) && sameBits(a.area, b.area) &&
           sameBits(a.volume, b.volume) && sameBits(a.energy, b.energy) &&
           sameBits(a.meanKappa, b.meanKappa) && a.bandVoxels == b.bandVoxels &&
           a.interfaceVoxels == b.interfaceVoxels && a.finite == b.finite &&
           (a.renormSeconds > 0.0) == (b.renormSeconds > 0.0);
}

}  // namespace curvflow::levelset::test
