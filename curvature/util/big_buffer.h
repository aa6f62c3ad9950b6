// SPDX-License-Identifier: Apache-2.0
/// @file curvature/util/big_buffer.h
/// @brief Uninitialised scratch storage for large arrays of trivially copyable values, backed
/// by transparent huge pages where Linux offers them (the madvise mode, Debian's default).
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

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace curvflow {

template <class T>
class BigBuffer {
    static_assert(std::is_trivially_copyable_v<T>, "BigBuffer holds plain values only");

public:
    BigBuffer() = default;
    /// @throw std::bad_alloc
    explicit BigBuffer(std::size_t n) : mSize(n) {
        if (n == 0) return;
        const std::size_t bytes = n * sizeof(T);
        void* p = nullptr;
        if (bytes >= kHugeFrom) {
            const std::size_t rounded = (bytes + kHuge - 1) / kHuge * kHuge;
            if (posix_memalign(&p, kHuge, rounded) != 0) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
            madvise(p, rounded, MADV_HUGEPAGE);  // a hint: without THP it is plain memory
#endif
        } else {
            p = std::malloc(bytes);
            if (!p) throw std::bad_alloc();
        }
        mData.reset(static_cast<T*>(p));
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
    static constexpr std::size_t kHuge = std::size_t(2) << 20;      // 2 MiB pages
    static constexpr std::size_t kHugeFrom = std::size_t(1) << 20;  // worth it from 1 MiB
    struct Free {
        void operator()(T* p) const { std::free(p); }
    };
    std::unique_ptr<T[], Free> mData;
    std::size_t mSize = 0;
};

}  // namespace curvflow
