// SPDX-License-Identifier: Apache-2.0
/// @file tests/curvature/probe_test_grids.h
/// @brief Grids the probe tests share.
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>
#include <random>

#include "curvature/fields.h"

namespace curvflow::curvature::testgrids {

/// A grid whose footprints meet every kind of tree content: dense leaves with random values,
/// leaves with inactive voxels, an active and an inactive tile the size of a leaf, and the
/// background; leaves at negative coordinates too.
inline openvdb::FloatGrid::Ptr mixedContentGrid() {
    openvdb::FloatGrid::Ptr grid = openvdb::FloatGrid::create(-0.75f);
    grid->setTransform(makeTransform(Eigen::Vector3d(0.1, 0.12, 0.15).asDiagonal(),
                                     Eigen::Vector3d(0.3, -0.2, 0.1)));
    openvdb::FloatGrid::Accessor acc = grid->getAccessor();
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> value(-2.0f, 2.0f);
    std::uniform_int_distribution<int> coin(0, 9);
    for (int x = -8; x < 16; ++x) {
        for (int y = -8; y < 16; ++y) {
            for (int z = -8; z < 8; ++z) {
                if (x >= 8 && y >= 8) continue;  // leave this corner to tiles / background
                acc.setValue(openvdb::Coord(x, y, z), value(rng));
                if (x < 0 && coin(rng) == 0) acc.setValueOff(openvdb::Coord(x, y, z));
            }
        }
    }
    grid->tree().addTile(1, openvdb::Coord(8, 8, -8), 1.25f, true);   // active, leaf-sized
    grid->tree().addTile(1, openvdb::Coord(8, 8, 0), -0.5f, false);   // inactive
    return grid;
}

}  // namespace curvflow::curvature::testgrids
