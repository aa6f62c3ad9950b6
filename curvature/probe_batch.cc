// SPDX-License-Identifier: Apache-2.0
#include "curvature/probe_batch.h"

#include "curvature/util/error.h"
#include "curvature/util/math.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <tuple>

namespace curvflow::curvature {

namespace {

/// The 21 low bits of x spread to every third bit (bit i -> bit 3 i).
std::uint64_t spreadBits(std::uint64_t x) {
    x &= 0x1fffffu;
    x = (x | x << 32) & 0x1f00000000ffffULL;
    x = (x | x << 16) & 0x1f0000ff0000ffULL;
    x = (x | x << 8) & 0x100f00f00f00f00fULL;
    x = (x | x << 4) & 0x10c30c30c30c30c3ULL;
    x = (x | x << 2) & 0x1249249249249249ULL;
    return x;
}

}  // namespace

bool alreadyCoherent(const Eigen::Matrix3d& J, const Eigen::Vector3d& offset,
                     const Eigen::Vector3d* pointsWorld, std::size_t count) {
    if (count < 2) return true;
    constexpr std::size_t kPairs = 1024;
    const std::size_t pairs = std::min(kPairs, count - 1);
    auto cellOf = [&](std::size_t i, std::int64_t c[3]) {
        const Eigen::Vector3d x = J * pointsWorld[i] + offset;
        for (int a = 0; a < 3; ++a) {
            if (!(std::abs(x[a]) < 1e9)) return false;
            c[a] = floorToInt(x[a]);
        }
        return true;
    };
    std::size_t same = 0, ascendingZyx = 0, ascendingXyz = 0;
    std::int64_t lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
        lo[a] = std::numeric_limits<std::int64_t>::max();
        hi[a] = std::numeric_limits<std::int64_t>::min();
    }
    for (std::size_t p = 0; p < pairs; ++p) {
        const std::size_t i = (count - 1) * p / pairs;
        std::int64_t a[3], b[3];
        if (!cellOf(i, a) || !cellOf(i + 1, b)) continue;
        if ((a[0] >> 3) == (b[0] >> 3) && (a[1] >> 3) == (b[1] >> 3) && (a[2] >> 3) == (b[2] >> 3)) {
            ++same;
        }
        ascendingZyx += std::make_tuple(a[2], a[1], a[0]) <= std::make_tuple(b[2], b[1], b[0]);
        ascendingXyz += std::make_tuple(a[0], a[1], a[2]) <= std::make_tuple(b[0], b[1], b[2]);
        for (int k = 0; k < 3; ++k) {
            lo[k] = std::min({lo[k], a[k], b[k]});
            hi[k] = std::max({hi[k], a[k], b[k]});
        }
    }
    if (2 * same >= pairs) return true;
    // A raster order (sorted by cell, z then y then x, or x then y then z) sweeps the volume
    // slab by slab: a footprint's data was fetched by the rows just before it, as long as a
    // slab of 8 planes of the sweep fits in cache. Such a list is kept as given: sorting it
    // into Morton order would buy no locality and cost the sort, and the random point reads
    // and row writes it brings (docs/benchmarks.md).
    constexpr double kSlabBytes = 4.0 * (1 << 20);
    auto slab = [&](int u, int v) {
        return 8.0 * sizeof(float) * double(hi[u] - lo[u] + 1) * double(hi[v] - lo[v] + 1);
    };
    const std::size_t most = pairs - pairs / 10;
    if (ascendingZyx >= most && hi[0] >= lo[0] && slab(0, 1) <= kSlabBytes) return true;
    if (ascendingXyz >= most && hi[1] >= lo[1] && slab(1, 2) <= kSlabBytes) return true;
    return false;
}

LocalityOrder localityOrder(const Eigen::Matrix3d& J, const Eigen::Vector3d& offset,
                            const Eigen::Vector3d* pointsWorld, std::size_t count) {
    CF_CHECK(ConfigError, count < std::numeric_limits<std::uint32_t>::max(),
             "localityOrder: at most 2^32 - 1 points, got ", count);
    constexpr double kFar = 1e9;
    // Keys of at most 3 x 10 bits (wider extents are ordered by blocks of 2^k cells) and a
    // 'far' bit above them, packed with the point's index: key << 32 | index, one array.
    constexpr int kAxisBits = 10;
    constexpr std::uint64_t kFarKey = std::uint64_t(1) << 30;
    auto cellOf = [&](std::size_t i, std::int64_t c[3]) {
        const Eigen::Vector3d x = J * pointsWorld[i] + offset;
        if (!(std::abs(x[0]) < kFar && std::abs(x[1]) < kFar && std::abs(x[2]) < kFar)) return false;
        for (int a = 0; a < 3; ++a) c[a] = floorToInt(x[a]);
        return true;
    };
    // Fixed chunks (not TBB's adaptive ranges): the radix passes need the same split for
    // their histogram and their scatter, and the result must not depend on the thread count.
    const std::size_t nChunks = std::max<std::size_t>(1, std::min<std::size_t>(64, count / 8192));
    auto chunkBegin = [&](std::size_t c) { return count * c / nChunks; };
    auto forChunks = [&](auto&& f) {
        tbb::parallel_for(std::size_t(0), nChunks, [&](std::size_t c) { f(c, chunkBegin(c), chunkBegin(c + 1)); });
    };
    struct Box {
        std::int64_t lo[3], hi[3];
    };
    // The box of the cells, from every 16th point: the key only needs an origin and a width,
    // and a point outside them is clamped in (its place in the order is then approximate,
    // which costs locality, never correctness), a sixteenth of the reads of a full pass.
    constexpr std::size_t kStride = 16;
    std::vector<Box> boxes(nChunks);
    forChunks([&](std::size_t ci, std::size_t b, std::size_t e) {
        Box box;
        for (int a = 0; a < 3; ++a) {
            box.lo[a] = std::numeric_limits<std::int64_t>::max();
            box.hi[a] = std::numeric_limits<std::int64_t>::min();
        }
        for (std::size_t i = (b + kStride - 1) / kStride * kStride; i < e; i += kStride) {
            std::int64_t c[3];
            if (!cellOf(i, c)) continue;
            for (int a = 0; a < 3; ++a) {
                box.lo[a] = std::min(box.lo[a], c[a]);
                box.hi[a] = std::max(box.hi[a], c[a]);
            }
        }
        boxes[ci] = box;
    });
    std::int64_t lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
        lo[a] = std::numeric_limits<std::int64_t>::max();
        hi[a] = std::numeric_limits<std::int64_t>::min();
    }
    for (const Box& box : boxes) {
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], box.lo[a]);
            hi[a] = std::max(hi[a], box.hi[a]);
        }
    }
    int bits = 0;  // per axis, from a leaf-aligned origin
    for (int a = 0; a < 3; ++a) {
        if (hi[a] < lo[a]) lo[a] = hi[a] = 0;  // no sampled point inside: any origin
        lo[a] &= ~std::int64_t(7);
        const std::uint64_t extent = static_cast<std::uint64_t>(hi[a] - lo[a]);
        int b = 0;
        while ((extent >> b) != 0) ++b;
        bits = std::max(bits, b);
    }
    const int drop = std::max(0, bits - kAxisBits);  // coarsen cells to 2^drop-blocks
    bits -= drop;
    const std::int64_t width = std::int64_t(1) << (bits + drop);
    BigBuffer<std::uint64_t> kv(count), tmp(count);
    std::vector<char> farIn(nChunks, 0);
    forChunks([&](std::size_t ci, std::size_t b, std::size_t e) {
        bool far = false;
        for (std::size_t i = b; i < e; ++i) {
            std::int64_t c[3];
            std::uint64_t k = kFarKey;
            if (cellOf(i, c)) {
                k = 0;
                for (int a = 0; a < 3; ++a) {
                    const std::int64_t r = std::clamp<std::int64_t>(c[a] - lo[a], 0, width - 1);
                    k |= spreadBits(static_cast<std::uint64_t>(r) >> drop) << a;
                }
            } else {
                far = true;
            }
            kv[i] = k << 32 | i;
        }
        farIn[ci] = far;
    });
    const bool anyFar = std::find(farIn.begin(), farIn.end(), 1) != farIn.end();
    // LSD radix sort on the key half, 8-bit digits; stable (equal keys keep their order):
    // chunk c's share of bucket d goes after chunks 0 .. c-1's.
    constexpr int kDigit = 8;
    constexpr std::size_t kBuckets = std::size_t(1) << kDigit;
    const int keyBits = anyFar ? 31 : 3 * bits;
    std::vector<std::size_t> hist(nChunks * kBuckets);
    for (int shift = 32; shift < 32 + keyBits; shift += kDigit) {
        forChunks([&](std::size_t c, std::size_t b, std::size_t e) {
            std::size_t* h = hist.data() + c * kBuckets;
            std::fill(h, h + kBuckets, std::size_t(0));
            for (std::size_t i = b; i < e; ++i) ++h[(kv[i] >> shift) & (kBuckets - 1)];
        });
        std::size_t sum = 0;
        for (std::size_t d = 0; d < kBuckets; ++d) {
            for (std::size_t c = 0; c < nChunks; ++c) {
                const std::size_t n = hist[c * kBuckets + d];
                hist[c * kBuckets + d] = sum;
                sum += n;
            }
        }
        forChunks([&](std::size_t c, std::size_t b, std::size_t e) {
            std::size_t* h = hist.data() + c * kBuckets;
            for (std::size_t i = b; i < e; ++i) tmp[h[(kv[i] >> shift) & (kBuckets - 1)]++] = kv[i];
        });
        kv.swap(tmp);
    }
    return LocalityOrder(std::move(kv));
}

int tableColumns(const MeasureSet& set) {
    int c = 1;
    for (Measure m : set.askedList()) c += componentCount(m);
    return c;
}

std::vector<std::string> tableColumnNames(const MeasureSet& set) {
    std::vector<std::string> out;
    for (Measure m : set.askedList()) {
        for (const std::string& c : columnNames(m)) out.push_back(c);
    }
    out.push_back("flags");
    return out;
}

void measureTable(const openvdb::FloatGrid& grid, const FilterSet& filters, const MeasureSet& set,
                  Inside inside, const Eigen::Vector3d* pointsWorld, std::size_t count,
                  double* table, const Eigen::Vector3d& view, const EvaluateOptions& options,
                  std::size_t grain, bool sortForLocality) {
    LocalityOrder order;
    {
        Probe check(grid, filters);  // throw here, on the calling thread, if unusable
        if (sortForLocality && count >= kLocalitySortMin) {
            check.visit([&](auto& p) {
                const Eigen::Matrix3d& J = p.indexFromWorldJacobian();
                const Eigen::Vector3d offset = p.indexFromWorld(Eigen::Vector3d::Zero());
                if (!alreadyCoherent(J, offset, pointsWorld, count)) {
                    order = localityOrder(J, offset, pointsWorld, count);
                }
            });
        }
    }
    const Need need = set.maxNeed();
    const std::size_t columns = static_cast<std::size_t>(tableColumns(set));
    const LeafTable leaves(grid);  // once, shared by the tasks' probes
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, count, grain),
                      [&](const tbb::blocked_range<std::size_t>& r) {
        Probe probe(grid, filters);
        probe.setLeafTable(&leaves);
        probe.visit([&](auto& p) {
            p.setGradientThreshold(options.gradientThreshold);
            // Probes in blocks of four, then their evaluations side by side in vectors:
            // each evaluation is one long dependency chain (square roots, a division), and
            // adjacent independent chains let the core overlap them.
            constexpr std::size_t kGroup = SampleBlock::kLanes;
            SampleBlock block;
            const Eigen::Vector3d* points[kGroup];
            double* rows[kGroup];
            for (std::size_t k0 = r.begin(); k0 < r.end(); k0 += kGroup) {
                const std::size_t n = std::min(kGroup, r.end() - k0);
                for (std::size_t g = 0; g < n; ++g) {
                    const std::size_t k = k0 + g;
                    std::size_t i = k;
                    if (!order.empty()) {
                        // in locality order the point and its row are random accesses:
                        // fetch them a few probes ahead so their misses do not stall
                        constexpr std::size_t kAhead = 8;
                        if (k + kAhead < r.end()) {
                            const std::size_t j = order[k + kAhead];
                            __builtin_prefetch(pointsWorld + j);
                            __builtin_prefetch(table + j * columns, 1);
                        }
                        i = order[k];
                    }
                    points[g] = pointsWorld + i;
                    rows[g] = table + i * columns;
                }
                p.atWorld4(points, static_cast<int>(n), need, block);
                evaluateBlock(block, set, inside, view, options, rows);
            }
        });
    });
}

}  // namespace curvflow::curvature
