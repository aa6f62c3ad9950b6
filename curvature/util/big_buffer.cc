// SPDX-License-Identifier: Apache-2.0
#include "curvature/util/big_buffer.h"

#include <algorithm>
#include <cstdint>
#include <mutex>
#include <vector>

namespace curvflow::detail {

namespace {
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kPooled = false;  // ASan sees each block on its own
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kPooled = false;
#else
constexpr bool kPooled = true;
#endif
#else
constexpr bool kPooled = true;
#endif

/// The process-wide pool, never destroyed: BigVectors with static storage may be destroyed
/// after it would be.
HugePagePool& pool() {
    static HugePagePool* p = new HugePagePool;
    return *p;
}

/// The pool's order for a block of `bytes`, or -1 when the block is not pooled.
int pooledOrder(std::size_t bytes) {
    if (!kPooled || bytes < kPoolMin || bytes > kHugePage) return -1;
    return HugePagePool::orderOf(bytes);
}
}  // namespace

HugePagePool::~HugePagePool() {
    for (char* page : freeList(kMaxOrder)) std::free(page);
}

int HugePagePool::orderOf(std::size_t bytes) {
    int k = kMinOrder;
    while ((std::size_t(1) << k) < bytes) ++k;
    return k;
}

std::size_t HugePagePool::pages() const {
    std::lock_guard<std::mutex> lock(mMutex);
    return mPages;
}

void* HugePagePool::allocate(int order) {
    std::lock_guard<std::mutex> lock(mMutex);
    int j = order;
    while (j <= kMaxOrder && freeList(j).empty()) ++j;
    char* block;
    if (j > kMaxOrder) {
        block = static_cast<char*>(allocateHuge(kHugePage));
        ++mPages;
        j = kMaxOrder;
    } else {
        block = freeList(j).back();
        freeList(j).pop_back();
    }
    while (j > order) {  // split: keep the lower half, free the upper
        --j;
        freeList(j).push_back(block + (std::size_t(1) << j));
    }
    return block;
}

void HugePagePool::release(void* p, int order) noexcept {
    std::lock_guard<std::mutex> lock(mMutex);
    char* block = static_cast<char*>(p);
    for (int k = order; k < kMaxOrder; ++k) {  // merge with free buddies
        const std::uintptr_t at = std::uintptr_t(block);
        const std::uintptr_t page = at & ~std::uintptr_t(kHugePage - 1);
        char* buddy = reinterpret_cast<char*>(page + ((at - page) ^ (std::uintptr_t(1) << k)));
        auto& list = freeList(k);
        const auto it = std::find(list.begin(), list.end(), buddy);
        if (it == list.end()) {
            list.push_back(block);
            return;
        }
        *it = list.back();
        list.pop_back();
        block = std::min(block, buddy);
    }
    if (int(freeList(kMaxOrder).size()) < mCachedPages) {  // a whole page is free again
        freeList(kMaxOrder).push_back(block);
    } else {
        std::free(block);
        --mPages;
    }
}

void* allocateHuge(std::size_t bytes) {
    void* p = nullptr;
    const std::size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
    if (posix_memalign(&p, kHugePage, rounded) != 0) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    madvise(p, rounded, MADV_HUGEPAGE);  // a hint: without THP it is plain memory
#endif
    return p;
}

bool poolEnabled() { return kPooled; }

void* allocatePooled(std::size_t bytes) {
    const int order = pooledOrder(bytes);
    if (order >= 0) return pool().allocate(order);
    if (bytes >= kPoolMin) return allocateHuge(bytes);
    void* p = std::malloc(bytes > 0 ? bytes : 1);
    if (!p) throw std::bad_alloc();
    return p;
}

void freePooled(void* p, std::size_t bytes) noexcept {
    if (!p) return;
    const int order = pooledOrder(bytes);
    if (order >= 0) {
        pool().release(p, order);
    } else {
        std::free(p);
    }
}

}  // namespace curvflow::detail
