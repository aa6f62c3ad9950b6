// SPDX-License-Identifier: Apache-2.0
#include "levelset/band_layout.h"

#include <openvdb/tree/LeafManager.h>

#include <algorithm>
#include <cmath>
#include <utility>

#include "curvature/util/math.h"

namespace curvflow::levelset::detail {

using openvdb::Coord;

void FlatBand::build(openvdb::FloatGrid& grid, bool threaded) {
    using Leaf = openvdb::FloatTree::LeafNodeType;
    constexpr int kDim = int(Leaf::DIM);
    openvdb::tree::LeafManager<openvdb::FloatTree> leafs(grid.tree());
    const std::size_t nLeafs = leafs.leafCount();
    // A voxel's index: its leaf's first index plus the active voxels before it in the
    // leaf, counted row by row (a row is the 8 voxels along z at one x, y: one byte of the
    // value mask). No index tree is allocated: a tree the size of the band would be fresh
    // memory at every rebuild, whose page faults cost more than the whole build.
    struct LeafInfo {
        std::int32_t first;
        std::int32_t rowStart[64];  // active voxels of the leaf before row x * 8 + y
        std::uint8_t rowBits[64];   // bit z: voxel (x, y, z) is active
        std::int32_t face[6];       // leaf numbers of the face neighbours, -1 where none
    };
    BigVector<LeafInfo> info(nLeafs);
    std::int32_t count = 0;
    for (std::size_t n = 0; n < nLeafs; ++n) {
        const auto& mask = leafs.leaf(n).getValueMask();
        LeafInfo& l = info[n];
        l.first = count;
        std::int32_t c = 0;
        for (int r = 0; r < 64; ++r) {
            const unsigned bits =
                unsigned(mask.template getWord<std::uint64_t>(openvdb::Index(r >> 3)) >> (8 * (r & 7))) & 0xffu;
            l.rowBits[r] = std::uint8_t(bits);
            l.rowStart[r] = c;
            c += popcount64(bits);
        }
        count += c;
    }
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
                    info[n].face[2 * a + s] =
                        it != byOrigin.end() && it->first == o ? it->second : -1;
                }
            }
        });
    }
    leafFace.resize(nLeafs);
    for (std::size_t n = 0; n < nLeafs; ++n) {
        std::copy(std::begin(info[n].face), std::end(info[n].face), leafFace[n].begin());
    }
    slot.resize(std::size_t(count));
    nb.resize(std::size_t(count));
    value.resize(std::size_t(count));
    phi.resize(std::size_t(count));
    leafCount = grid.tree().leafCount();
    activeVoxels = grid.tree().activeVoxelCount();
    static_assert(kDim == 8, "rows of 8 voxels: one byte of the value mask");
    // rank[bits][z]: the set bits of `bits` below bit z (a row's voxels before voxel z)
    static const std::array<std::array<std::uint8_t, 8>, 256> rank = [] {
        std::array<std::array<std::uint8_t, 8>, 256> t{};
        for (unsigned bits = 0; bits < 256; ++bits) {
            for (unsigned z = 0; z < 8; ++z) {
                t[bits][z] = std::uint8_t(popcount64(bits & ((1u << z) - 1u)));
            }
        }
        return t;
    }();
    // A neighbour row: its active bits and the index of its first active voxel (the
    // row of an absent leaf has no bits).
    struct Row {
        unsigned bits = 0;
        std::int32_t first = 0;
    };
    auto rowOf = [&](std::int32_t leaf, int r) {
        Row row;
        if (leaf >= 0) {
            const LeafInfo& l = info[std::size_t(leaf)];
            row.bits = l.rowBits[r];
            row.first = l.first + l.rowStart[r];
        }
        return row;
    };
    BigVector<std::uint8_t> onEdge(static_cast<std::size_t>(count));
    forEachLeaf(nLeafs, threaded, [&](std::size_t n) {
        Leaf& leaf = leafs.leaf(n);
        const LeafInfo& l = info[n];
        const std::int32_t self = std::int32_t(n);
        float* data = leaf.buffer().data();
        for (int r = 0; r < 64; ++r) {
            const unsigned bits = l.rowBits[r];
            if (!bits) continue;
            const int x = r >> 3, y = r & 7;
            // -x, +x, -y, +y rows (same z lanes); across a leaf face, the neighbour leaf's
            // far side. -z, +z: the row continues into the leaves below and above.
            const Row side[4] = {
                x > 0 ? rowOf(self, r - 8) : rowOf(l.face[0], 56 + y),
                x < 7 ? rowOf(self, r + 8) : rowOf(l.face[1], y),
                y > 0 ? rowOf(self, r - 1) : rowOf(l.face[2], 8 * x + 7),
                y < 7 ? rowOf(self, r + 1) : rowOf(l.face[3], 8 * x)};
            const Row below = rowOf(l.face[4], r), above = rowOf(l.face[5], r);
            // z - 1 and z + 1 active, lane by lane (lane 0 from below, lane 7 from above)
            const unsigned down = ((bits << 1) | (below.bits >> 7)) & 0xffu;
            const unsigned up = (bits >> 1) | ((above.bits & 1u) << 7);
            const unsigned inner =
                side[0].bits & side[1].bits & side[2].bits & side[3].bits & down & up;
            const std::int32_t belowTop = below.first + rank[below.bits][7];
            const std::int32_t aboveBottom = above.first;
            std::int32_t i = l.first + l.rowStart[r];
            for (unsigned rest = bits; rest; rest &= rest - 1, ++i) {
                const int z = __builtin_ctz(rest);
                const openvdb::Index pos = openvdb::Index(8 * r + z);
                value[std::size_t(i)] = data + pos;
                slot[std::size_t(i)] = std::uint32_t(n) * Leaf::SIZE + pos;
                Neighbours& out = nb[std::size_t(i)];
                for (int f = 0; f < 4; ++f) {
                    const Row& q = side[f];
                    out[std::size_t(f)] = (q.bits >> z) & 1u ? q.first + rank[q.bits][z] : i;
                }
                out[4] = (down >> z) & 1u ? (z > 0 ? i - 1 : belowTop) : i;
                out[5] = (up >> z) & 1u ? (z < 7 ? i + 1 : aboveBottom) : i;
                onEdge[std::size_t(i)] = std::uint8_t(((inner >> z) & 1u) ^ 1u);
            }
        }
    });
    edge.resize(std::size_t(count));
    std::size_t edges = 0;
    for (std::size_t i = 0; i < std::size_t(count); ++i) {  // branch-free compaction
        edge[edges] = std::int32_t(i);
        edges += onEdge[i];
    }
    edge.resize(edges);
}


void FlatBand::load(bool threaded) {
    forEachBlock(size(), threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i) phi[i] = *value[i];
    });
}

void InnerRows::select(const FlatBand& band, float limit, bool threaded) {
    // The inner voxels in FlatBand order, branch-free (about half the band is selected).
    mInner.resize(band.size());
    std::size_t n = 0;
    for (std::size_t i = 0; i < band.size(); ++i) {
        mInner[n] = std::int32_t(i);
        n += std::abs(band.phi[i]) < limit;
    }
    count = n;
    // Their rows: consecutive inner voxels with the same leaf, x and y share a row.
    lanes.assign(1, 0);
    first.assign(1, 0);
    voxel.assign(8, 0);
    const std::size_t keys = band.leafFace.size() * 64;
    if (mRowOfKey.size() != keys) mRowOfKey.assign(keys, 0);
    std::uint32_t lastKey = ~0u;
    for (std::size_t k = 0; k < n; ++k) {
        const std::int32_t i = mInner[k];
        const std::uint32_t s = band.slot[std::size_t(i)], key = s >> 3;
        if (key != lastKey) {
            mRowOfKey[key] = std::int32_t(lanes.size());
            lanes.push_back(0);
            first.push_back(std::int32_t(k));
            voxel.insert(voxel.end(), 8, i);  // lanes that stay empty: the row's first voxel
            lastKey = key;
        }
        lanes.back() = std::uint8_t(lanes.back() | (1u << (s & 7)));
        voxel[8 * (lanes.size() - 1) + (s & 7)] = i;
    }
    for (auto& face : nb) face.assign(lanes.size(), 0);
    // Keys of rows: leaf n, x, y. Neighbours within the leaf, else in the face leaf.
    forEachBlock(lanes.size() - 1, threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t r = b + 1; r < e + 1; ++r) {
            const std::uint32_t key = band.slot[std::size_t(voxel[8 * r])] >> 3, leaf = key >> 6;
            const int x = int((key >> 3) & 7), y = int(key & 7);
            const auto& face = band.leafFace[leaf];
            auto at = [&](std::int32_t l, int xx, int yy) -> std::int32_t {
                return l < 0 ? 0 : mRowOfKey[std::uint32_t(l) * 64 + std::uint32_t(xx * 8 + yy)];
            };
            const std::int32_t self = std::int32_t(leaf);
            nb[0][r] = x > 0 ? at(self, x - 1, y) : at(face[0], 7, y);
            nb[1][r] = x < 7 ? at(self, x + 1, y) : at(face[1], 0, y);
            nb[2][r] = y > 0 ? at(self, x, y - 1) : at(face[2], x, 7);
            nb[3][r] = y < 7 ? at(self, x, y + 1) : at(face[3], x, 0);
            nb[4][r] = at(face[4], x, y);
            nb[5][r] = at(face[5], x, y);
        }
    });
    for (std::size_t r = 1; r < lanes.size(); ++r) {
        mRowOfKey[band.slot[std::size_t(voxel[8 * r])] >> 3] = 0;
    }
}

}  // namespace curvflow::levelset::detail
