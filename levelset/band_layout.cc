// SPDX-License-Identifier: Apache-2.0
#include "levelset/band_layout.h"

#include <openvdb/tree/LeafManager.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <utility>

#include "curvature/util/math.h"

namespace curvflow::levelset::detail {

using openvdb::Coord;

void BandRows::build(openvdb::FloatGrid& grid, bool threaded) {
    using Leaf = openvdb::FloatTree::LeafNodeType;
    constexpr int kDim = int(Leaf::DIM);
    static_assert(kDim == 8, "rows of 8 voxels: one byte of the value mask");
    openvdb::tree::LeafManager<openvdb::FloatTree> leafs(grid.tree());
    const std::size_t nLeafs = leafs.leafCount();
    // The face-neighbour leaves of every leaf (-x, +x, -y, +y, -z, +z; -1: none).
    BigVector<std::array<std::int32_t, 6>> face(nLeafs);
    {
        // Leaf numbers by origin: a sorted list (thousands of leaves, six lookups each).
        BigVector<std::pair<Coord, std::int32_t>> byOrigin(nLeafs);
        for (std::size_t n = 0; n < nLeafs; ++n) {
            byOrigin[n] = {leafs.leaf(n).origin(), std::int32_t(n)};
        }
        auto less = [](const std::pair<Coord, std::int32_t>& a,
                       const std::pair<Coord, std::int32_t>& b) { return a.first < b.first; };
        std::sort(byOrigin.begin(), byOrigin.end(), less);
        forEachLeaf(nLeafs, threaded, [&](std::size_t n) {
            for (int a = 0; a < 3; ++a) {
                for (int s = 0; s < 2; ++s) {
                    Coord o = leafs.leaf(n).origin();
                    o[a] += s ? kDim : -kDim;
                    const auto it = std::lower_bound(byOrigin.begin(), byOrigin.end(),
                                                     std::make_pair(o, 0), less);
                    face[n][std::size_t(2 * a + s)] =
                        it != byOrigin.end() && it->first == o ? it->second : -1;
                }
            }
        });
    }
    // The rows: one per leaf, x and y with an active voxel, numbered from 1 in leaf order. A
    // row's key is leaf * 64 + x * 8 + y (a row of the value mask: one byte of its words).
    mRowOfKey.assign(nLeafs * 64, 0);
    BigVector<std::uint32_t> keys(1, 0);
    data.assign(1, nullptr);
    active.assign(1, 0);
    for (std::size_t n = 0; n < nLeafs; ++n) {
        Leaf& leaf = leafs.leaf(n);
        const auto& mask = leaf.getValueMask();
        float* values = leaf.buffer().data();
        for (unsigned r = 0; r < 64; ++r) {
            const unsigned bits =
                unsigned(mask.template getWord<std::uint64_t>(openvdb::Index(r >> 3)) >>
                         (8 * (r & 7))) &
                0xffu;
            if (!bits) continue;
            mRowOfKey[64 * n + r] = std::int32_t(active.size());
            keys.push_back(std::uint32_t(64 * n + r));
            data.push_back(values + 8 * r);
            active.push_back(std::uint8_t(bits));
        }
    }
    const std::size_t nRows = active.size();
    for (auto& f : nb) f.assign(nRows, 0);
    BigVector<std::uint8_t> edgeBits(nRows, 0);
    forEachBlock(nRows - 1, threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t r = b + 1; r < e + 1; ++r) {
            const std::uint32_t key = keys[r], n = key >> 6;
            const int x = int((key >> 3) & 7), y = int(key & 7);
            const auto& f = face[n];
            auto at = [&](std::int32_t leaf, int xx, int yy) -> std::int32_t {
                return leaf < 0 ? 0
                                : mRowOfKey[std::uint32_t(leaf) * 64 + std::uint32_t(xx * 8 + yy)];
            };
            const std::int32_t self = std::int32_t(n);
            nb[0][r] = x > 0 ? at(self, x - 1, y) : at(f[0], 7, y);
            nb[1][r] = x < 7 ? at(self, x + 1, y) : at(f[1], 0, y);
            nb[2][r] = y > 0 ? at(self, x, y - 1) : at(f[2], x, 7);
            nb[3][r] = y < 7 ? at(self, x, y + 1) : at(f[3], x, 0);
            nb[4][r] = at(f[4], x, y);
            nb[5][r] = at(f[5], x, y);
            // edge voxels: active, with an inactive face neighbour
            const unsigned own = active[r];
            const unsigned down =
                ((own << 1) | (unsigned(active[std::size_t(nb[4][r])]) >> 7)) & 0xffu;
            const unsigned up = (own >> 1) | ((unsigned(active[std::size_t(nb[5][r])]) & 1u) << 7);
            unsigned inner = down & up;
            for (int k = 0; k < 4; ++k) inner &= active[std::size_t(nb[std::size_t(k)][r])];
            edgeBits[r] = std::uint8_t(own & ~inner);
        }
    });
    edgeRows.clear();
    edge.clear();
    for (std::size_t r = 1; r < nRows; ++r) {
        if (!edgeBits[r]) continue;
        edgeRows.push_back(std::int32_t(r));
        edge.push_back(edgeBits[r]);
    }
    leafCount = grid.tree().leafCount();
    activeVoxels = grid.tree().activeVoxelCount();
}

void BandRows::load(float* phi, bool threaded) const {
    std::memset(phi, 0, 8 * sizeof(float));  // row 0, the empty row
    forEachBlock(rows() - 1, threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t r = b + 1; r < e + 1; ++r)
            std::memcpy(phi + 8 * r, data[r], 8 * sizeof(float));
    });
}

void InnerBand::select(const BandRows& band, const float* phi, float limit, bool threaded) {
    const std::size_t nRows = band.rows();
    lanes.resize(nRows);
    lanes[0] = 0;
    forEachBlock(nRows - 1, threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t r = b + 1; r < e + 1; ++r) {
            const float* v = phi + 8 * r;
            unsigned bits = 0;
            for (unsigned z = 0; z < 8; ++z) bits |= unsigned(std::abs(v[z]) < limit) << z;
            lanes[r] = std::uint8_t(bits & band.active[r]);
        }
    });
    // The rows holding inner voxels and their first inner indices, branch-free.
    rows.resize(nRows);
    first.resize(nRows);
    std::size_t n = 0, m = 0;
    for (std::size_t r = 1; r < nRows; ++r) {
        rows[m] = std::int32_t(r);
        first[m] = std::int32_t(n);
        m += lanes[r] != 0;
        n += std::size_t(popcount64(lanes[r]));
    }
    rows.resize(m);
    first.resize(m);
    count = n;
}

}  // namespace curvflow::levelset::detail
