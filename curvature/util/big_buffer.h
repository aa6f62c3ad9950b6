// SPDX-License-Identifier: Apache-2.0
/// @file curvature/util/big_buffer.h
/// @brief Storage for large arrays backed by transparent huge pages where Linux offers them
/// (the madvise mode, Debian's default): BigBuffer (uninitialised scratch of trivially
/// copyable values) and BigVector (a std::vector with that allocation).
///
/// Why: a fresh multi-megabyte allocation is paid for page by page on first touch, and a
/// page fault (dearer still in a virtual machine) costs far more than the page it maps: a
/// 2 MiB page takes one fault where 4 KiB pages take 512. A batch of 200 000 probes that sorts
/// its points for locality needs ~3 MB of scratch, several hundred faults in 4 KiB pages.
/// std::vector also zero-fills; this does not.
#pragma once

#include <cstddef>
#include <cstdlib>
#include <memory>
#include <mutex>
#include <new>
#include <type_traits>
#include <vector>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace curvflow {

namespace detail {
inline constexpr std::size_t kHugePage = std::size_t(2) << 20;      // 2 MiB pages

/// `bytes` (rounded up to 2 MiB) of uninitialised memory on 2 MiB-aligned transparent huge
/// pages; release with std::free. @throw std::bad_alloc
void* allocateHuge(std::size_t bytes);

/// `bytes` of uninitialised memory, on 2 MiB-aligned transparent huge pages from `hugeFrom`
/// bytes on (below, malloc). @throw std::bad_alloc
inline void* allocateBig(std::size_t bytes, std::size_t hugeFrom = std::size_t(1) << 20) {
    if (bytes >= hugeFrom) return allocateHuge(bytes);
    void* p = std::malloc(bytes > 0 ? bytes : 1);
    if (!p) throw std::bad_alloc();
    return p;
}

/// Blocks from kPoolMin to 2 MiB come from a shared pool of huge pages.
inline constexpr std::size_t kPoolMin = std::size_t(64) << 10;

/// A buddy allocator over 2 MiB huge pages: blocks of 64 KiB .. 2 MiB in powers of two,
/// each aligned to its size. Thread-safe. allocatePooled() uses one process-wide instance.
class HugePagePool {
public:
    static constexpr int kMinOrder = 16, kMaxOrder = 21;  // 64 KiB, 2 MiB
    /// Wholly free pages kept for reuse instead of freed (a process-wide pool keeps a few so
    /// that an array released and allocated again does not fault in a new page).
    explicit HugePagePool(int cachedPages = 2) : mCachedPages(cachedPages) {
        for (auto& list : mFree) list.reserve(64);
    }
    HugePagePool(const HugePagePool&) = delete;
    HugePagePool& operator=(const HugePagePool&) = delete;
    /// Frees the cached pages (blocks still allocated are the owner's leak).
    ~HugePagePool();
    /// The buddy order of a block of `bytes` (kMinOrder .. kMaxOrder); bytes <= 2 MiB.
    static int orderOf(std::size_t bytes);
    /// A block of 2^order bytes. @throw std::bad_alloc
    void* allocate(int order);
    /// Return a block from allocate(order).
    void release(void* p, int order) noexcept;
    /// Huge pages taken from the system and not yet returned.
    std::size_t pages() const;

private:
    std::vector<char*>& freeList(int order) { return mFree[std::size_t(order - kMinOrder)]; }
    int mCachedPages;
    std::size_t mPages = 0;
    mutable std::mutex mMutex;
    std::vector<char*> mFree[kMaxOrder - kMinOrder + 1];
};

/// `bytes` of uninitialised memory for HugePageAllocator: below kPoolMin from malloc; up to
/// 2 MiB a block of the next power of two from a buddy allocator over shared 2 MiB huge
/// pages (so ten arrays of 300 KiB fault in two huge pages, not ten); above, allocateHuge.
/// Sanitizer builds take every block from malloc. Release with freePooled(p, bytes), the same
/// bytes. Thread-safe. @throw std::bad_alloc
void* allocatePooled(std::size_t bytes);
void freePooled(void* p, std::size_t bytes) noexcept;
/// false in sanitizer builds: allocatePooled() then takes every block from malloc.
bool poolEnabled();
}  // namespace detail

/// @brief std::allocator on allocatePooled(): the level-set evolvers' flat arrays (a few
/// hundred KiB to tens of MiB each, allocated when a band is built and reused while it lasts)
/// are faulted in on huge pages, and the arrays below 2 MiB share them (a huge page per array
/// would touch several times the memory the data needs, and page faults dominate a band's
/// first step).
template <class T>
struct HugePageAllocator {
    using value_type = T;
    HugePageAllocator() = default;
    template <class U>
    HugePageAllocator(const HugePageAllocator<U>&) noexcept {}
    T* allocate(std::size_t n) { return static_cast<T*>(detail::allocatePooled(n * sizeof(T))); }
    void deallocate(T* p, std::size_t n) noexcept { detail::freePooled(p, n * sizeof(T)); }
    template <class U>
    bool operator==(const HugePageAllocator<U>&) const noexcept { return true; }
    template <class U>
    bool operator!=(const HugePageAllocator<U>&) const noexcept { return false; }
};

/// @brief A std::vector on HugePageAllocator.
template <class T>
using BigVector = std::vector<T, HugePageAllocator<T>>;

template <class T>
class BigBuffer {
    static_assert(std::is_trivially_copyable_v<T>, "BigBuffer holds plain values only");

public:
    BigBuffer() = default;
    /// @throw std::bad_alloc
    explicit BigBuffer(std::size_t n) : mSize(n) {
        if (n == 0) return;
        mData.reset(static_cast<T*>(detail::allocateBig(n * sizeof(T))));
    }
    T* data() { return mData.get(); }
    const T* data() const { return mData.get(); }
    std::size_t size() const { return mSize; }
    T& operator[](std::size_t i) { return mData[i]; }
    const T& operator[](std::size_t i) const { return mData[i]; }
    void swap(BigBuffer& o) noexcept {
        mData.swap(o.mData);
        std::swap(mSize, o.mSize);
    }

private:
    struct Free {
        void operator()(T* p) const { std::free(p); }
    };
    std::unique_ptr<T[], Free> mData;
    std::size_t mSize = 0;
};

}  // namespace curvflow
