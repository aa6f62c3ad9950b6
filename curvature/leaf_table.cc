// SPDX-License-Identifier: Apache-2.0
#include "curvature/leaf_table.h"

#include <array>
#include <limits>

namespace curvflow::curvature {

LeafTable::LeafTable(const openvdb::FloatGrid& grid) : mGrid(&grid) {
    using LeafT = openvdb::FloatTree::LeafNodeType;
    static_assert(LeafT::LOG2DIM == 3, "LeafTable assumes 8^3 leaves");
    const openvdb::FloatTree& tree = grid.tree();
    const std::size_t leaves = tree.leafCount();
    if (leaves == 0) return;
    openvdb::Coord lo(std::numeric_limits<int>::max()), hi(std::numeric_limits<int>::min());
    for (auto it = tree.cbeginLeaf(); it; ++it) {
        lo.minComponent(it->origin());
        hi.maxComponent(it->origin());
    }
    std::size_t cells = 1;
    for (int a = 0; a < 3; ++a) {
        // the cells the leaves span, and one more: the empty layer past the last leaf
        // (LeafTable::strideX())
        const std::int64_t n = ((std::int64_t(hi[a]) - lo[a]) >> 3) + 2;
        if (n > std::int64_t(kMaxCells)) return;
        mDim[a] = unsigned(n);
        cells *= std::size_t(n);
        if (cells > kMaxCells) break;
    }
    if (cells > kMaxCells || cells > kMinFill * leaves) {
        mDim[0] = mDim[1] = mDim[2] = 0;
        return;
    }
    mLo = lo;
    mEntries.resize(cells);
    using MaskT = openvdb::util::NodeMask<LeafT::LOG2DIM>;
    for (auto it = tree.cbeginLeaf(); it; ++it) {
        const MaskT& mask = it->getValueMask();
        static const std::array<std::uint8_t, 64> kAllOn = [] {
            std::array<std::uint8_t, 64> a{};
            a.fill(0xFF);
            return a;
        }();
        Entry e;
        e.data = it->buffer().data();  // (loads a delayed-loading buffer now, once)
        e.maskBytes = kAllOn.data();
        if (!mask.isOn()) {
            // the mask's words as bytes: byte (8 x + y) holds the z-bits of leaf row (x, y)
            e.activeBytes = reinterpret_cast<const std::uint8_t*>(
                &const_cast<MaskT&>(mask).template getWord<std::uint64_t>(0));
            e.maskBytes = e.activeBytes;
        }
        mEntries[std::size_t(find(it->origin()) - mEntries.data())] = e;
    }
    // the neighbour bits: cells of the empty last layer (no leaf) keep 0 and are never read
    const std::size_t sx = strideX(), sy = strideY();
    for (unsigned i = 0; i + 1 < mDim[0]; ++i) {
        for (unsigned j = 0; j + 1 < mDim[1]; ++j) {
            for (unsigned k = 0; k + 1 < mDim[2]; ++k) {
                Entry* e = &mEntries[(std::size_t(i) * mDim[1] + j) * mDim[2] + k];
                if (!e->data) continue;
                for (unsigned o = 0; o < 8; ++o) {
                    const Entry& n = e[(o & 1) * sx + ((o >> 1) & 1) * sy + ((o >> 2) & 1)];
                    if (n.data) e->present |= std::uint8_t(1u << o);
                    if (n.data && !n.activeBytes) e->dense |= std::uint8_t(1u << o);
                }
            }
        }
    }
}

}  // namespace curvflow::curvature
