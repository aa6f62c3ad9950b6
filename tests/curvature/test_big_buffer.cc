// SPDX-License-Identifier: Apache-2.0
// BigVector's allocator: the huge-page buddy pool must hand out disjoint, aligned blocks that
// keep their contents whatever the order of allocation and release. And the inlined
// popcount the band builds use.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <random>
#include <utility>
#include <vector>

#include "curvature/util/big_buffer.h"
#include "curvature/util/math.h"

namespace curvflow {
namespace {

TEST(BigVector, BlocksAreDisjointAndKeepTheirContentsUnderRandomReleases) {
    std::mt19937 rng(7);
    // sizes from below the pool's smallest block to above its largest (2 MiB)
    std::uniform_int_distribution<std::size_t> words(1000, 900000);  // 4 KB .. 3.6 MB
    std::vector<std::pair<std::uint32_t, BigVector<std::uint32_t>>> live;
    std::uint32_t tag = 0;
    auto check = [&] {
        for (const auto& [t, v] : live) {
            for (std::size_t i = 0; i < v.size(); i += 97) {
                ASSERT_EQ(v[i], t * 2654435761u + std::uint32_t(i)) << "block " << t << " word " << i;
            }
        }
        // no two live blocks overlap
        std::vector<std::pair<std::uintptr_t, std::uintptr_t>> spans;
        for (const auto& [t, v] : live) {
            spans.emplace_back(std::uintptr_t(v.data()), std::uintptr_t(v.data() + v.size()));
        }
        std::sort(spans.begin(), spans.end());
        for (std::size_t k = 1; k < spans.size(); ++k) ASSERT_LE(spans[k - 1].second, spans[k].first);
    };
    for (int round = 0; round < 6; ++round) {
        for (int k = 0; k < 40; ++k) {
            const std::uint32_t t = ++tag;
            BigVector<std::uint32_t> v(words(rng));
            for (std::size_t i = 0; i < v.size(); ++i) v[i] = t * 2654435761u + std::uint32_t(i);
            live.emplace_back(t, std::move(v));
        }
        check();
        std::shuffle(live.begin(), live.end(), rng);
        live.resize(live.size() / 2);  // release a random half
        check();
    }
}

TEST(HugePagePool, BlocksAreAlignedToTheirSizeShareHugePagesAndMergeBack) {
    detail::HugePagePool pool(0);  // no cached pages: a wholly free page goes back at once
    const int k300 = detail::HugePagePool::orderOf(300000);
    EXPECT_EQ(k300, 19);  // 512 KiB
    EXPECT_EQ(detail::HugePagePool::orderOf(65536), 16);
    EXPECT_EQ(detail::HugePagePool::orderOf(65537), 17);
    // Four arrays of 300 KB: four 512 KiB buddies of one 2 MiB page, each aligned to 512 KiB.
    std::vector<void*> blocks;
    for (int i = 0; i < 4; ++i) blocks.push_back(pool.allocate(k300));
    EXPECT_EQ(pool.pages(), 1u);
    std::vector<std::uintptr_t> at;
    for (void* p : blocks) at.push_back(std::uintptr_t(p));
    std::sort(at.begin(), at.end());
    for (int i = 0; i < 4; ++i) {
        EXPECT_EQ(at[std::size_t(i)] % (std::size_t(512) << 10), 0u);
        EXPECT_EQ(at[std::size_t(i)] - at[0], std::size_t(i) * (std::size_t(512) << 10));
    }
    // A fifth needs a second page; 64 KiB blocks fill the rest of it.
    void* fifth = pool.allocate(k300);
    std::vector<void*> small;
    for (int i = 0; i < 24; ++i) small.push_back(pool.allocate(16));
    EXPECT_EQ(pool.pages(), 2u);
    // Released in any order, the buddies merge back into whole pages, which are freed.
    std::mt19937 rng(3);
    std::vector<std::pair<void*, int>> all;
    for (void* p : blocks) all.emplace_back(p, k300);
    for (void* p : small) all.emplace_back(p, 16);
    all.emplace_back(fifth, k300);
    std::shuffle(all.begin(), all.end(), rng);
    for (std::size_t i = 0; i + 1 < all.size(); ++i) pool.release(all[i].first, all[i].second);
    EXPECT_EQ(pool.pages(), 1u) << "the page of the last block is still in use";
    pool.release(all.back().first, all.back().second);
    EXPECT_EQ(pool.pages(), 0u);
}

TEST(Bits, Popcount64CountsTheSetBitsOfEveryWord) {
    std::mt19937_64 rng(11);
    for (int i = 0; i < 20000; ++i) {
        // random words of every density, and the edges
        std::uint64_t x = rng();
        if (i % 3 == 1) x &= rng();
        if (i % 3 == 2) x |= rng();
        if (i == 0) x = 0;
        if (i == 1) x = ~std::uint64_t(0);
        int bits = 0;
        for (int b = 0; b < 64; ++b) bits += int((x >> b) & 1u);
        ASSERT_EQ(popcount64(x), bits) << std::hex << x;
    }
}

}  // namespace
}  // namespace curvflow
