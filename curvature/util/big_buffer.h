// SPDX-License-Identifier: Apache-2.0
/// @file curvature/util/big_buffer.h
/// @brief Storage for large arrays backed by transparent huge pages where Linux offers them
/// (the madvise mode, Debian's default): BigBuffer (uninitialised scratch of trivially
/// copyable values) and BigVector (a std::vector with that allocation).
///
/// Why: a fresh multi-megabyte allocation is paid for page by page on first touch, and in a
/// virtual machine one 4 KiB page fault can cost 10 us or more (measured on the 2-core VM this
/// project runs on: 12 us, against 0.26 us per 4 KiB when the pages are 2 MiB). A batch of 200 000
/// probes that sorts its points for locality needs ~3 MB of scratch: 4 KiB pages would add
/// ~50 ns per point. std::vector also zero-fills; this does not.
#pragma once

#include <cstddef>
#include <cstdlib>
#include <memory>
#include <new>
#include <type_traits>
#include <vector>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace curvflow {

namespace detail {
inline constexpr std::size_t kHugePage = std::size_t(2) << 20;      // 2 MiB pages

/// `bytes` of uninitialised memory, on 2 MiB-aligned transparent huge pages from `hugeFrom`
/// bytes on (below, malloc). @throw std::bad_alloc
inline void* allocateBig(std::size_t bytes, std::size_t hugeFrom = std::size_t(1) << 20) {
    void* p = nullptr;
    if (bytes >= hugeFrom) {
        const std::size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
        if (posix_memalign(&p, kHugePage, rounded) != 0) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
        madvise(p, rounded, MADV_HUGEPAGE);  // a hint: without THP it is plain memory
#endif
    } else {
        p = std::malloc(bytes > 0 ? bytes : 1);
        if (!p) throw std::bad_alloc();
    }
    return p;
}
}  // namespace detail

/// @brief std::allocator with allocateBig() from 256 KiB: the level-set evolvers' flat arrays
/// (a few hundred KiB to tens of MiB each, allocated when a band is built and reused while it
/// lasts) are faulted in on huge pages. A 2 MiB page under an array of 256 KiB wastes memory
/// (at most 2 MiB per array) to save ~0.7 ms of 4 KiB page faults on this VM.
template <class T>
struct HugePageAllocator {
    using value_type = T;
    HugePageAllocator() = default;
    template <class U>
    HugePageAllocator(const HugePageAllocator<U>&) noexcept {}
    T* allocate(std::size_t n) {
        return static_cast<T*>(detail::allocateBig(n * sizeof(T), std::size_t(256) << 10));
    }
    void deallocate(T* p, std::size_t) noexcept { std::free(p); }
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
