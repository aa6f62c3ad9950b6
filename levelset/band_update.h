// SPDX-License-Identifier: Apache-2.0
/// @file levelset/band_update.h
/// @brief Internal: one explicit update of every band voxel of phi, in parallel over leaves
/// with double buffering (neighbours are read from the old values), plus the change
/// statistics on interface voxels, summed per leaf in leaf order (thread-count independent).
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

namespace curvflow::levelset::detail {

/// @brief Sums of the change of phi on interface voxels (|phi| < dx), in voxels.
struct ChangeSums {
    double sumSq = 0.0, maxAbs = 0.0;
    std::size_t count = 0;
    bool finite = true;
    double rms() const { return count ? std::sqrt(sumSq / double(count)) : 0.0; }
};

/// @brief Run `body(leafIndex)` over [0, count) in parallel (or serially).
template <class BodyT>
void forEachLeaf(std::size_t count, bool threaded, const BodyT& body) {
    auto run = [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t n = r.begin(); n != r.end(); ++n) body(n);
    };
    const tbb::blocked_range<std::size_t> range(0, count, 4);
    if (threaded) tbb::parallel_for(range, run); else run(range);
}

/// @brief phi += increment(state, ijk, phi(ijk)) at every active voxel, where `state` comes
/// from makeState() once per task (stencils, accessors: per-thread by copy).
/// Non-finite results are flagged (and written, so the caller sees them).
template <class MakeStateT, class IncrementT>
ChangeSums updateBand(openvdb::FloatGrid& phi, bool threaded, const MakeStateT& makeState,
                      const IncrementT& increment) {
    openvdb::tree::LeafManager<openvdb::FloatTree> leafs(phi.tree(), 1);
    std::vector<ChangeSums> sums(leafs.leafCount());
    const double dx = phi.voxelSize()[0];
    auto run = [&](const tbb::blocked_range<std::size_t>& r) {
        auto state = makeState();
        for (std::size_t n = r.begin(); n != r.end(); ++n) {
            ChangeSums s;
            auto& out = leafs.getBuffer(n, 1);
            for (auto it = leafs.leaf(n).cbeginValueOn(); it; ++it) {
                const float p = *it;
                const double d = increment(state, it.getCoord(), p);
                const float q = static_cast<float>(p + d);
                out.setValue(it.pos(), q);
                if (!std::isfinite(q)) { s.finite = false; continue; }
                if (std::abs(p) < dx) {
                    const double dv = d / dx;
                    s.sumSq += dv * dv;
                    s.maxAbs = std::max(s.maxAbs, std::abs(dv));
                    ++s.count;
                }
            }
            sums[n] = s;
        }
    };
    const tbb::blocked_range<std::size_t> range(0, leafs.leafCount(), 4);
    if (threaded) tbb::parallel_for(range, run); else run(range);
    leafs.swapLeafBuffer(1);
    ChangeSums total;
    for (const ChangeSums& s : sums) {
        total.sumSq += s.sumSq;
        total.maxAbs = std::max(total.maxAbs, s.maxAbs);
        total.count += s.count;
        total.finite = total.finite && s.finite;
    }
    return total;
}

}  // namespace curvflow::levelset::detail
