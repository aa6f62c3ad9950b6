// SPDX-License-Identifier: Apache-2.0
/// @file curvature/probe.h
/// @brief Continuous value, gradient and Hessian of an openvdb::FloatGrid at any world point,
/// by separable convolution with a FilterSet (paper Sec. 4).
///
/// Per probe: S weights per axis per derivative order at the fractional offset, then the S^3
/// neighbourhood is contracted (x -> y -> z with AVX2 + FMA, chosen at run time when the CPU
/// has them; z -> y -> x otherwise). Derivatives are taken in index space and mapped to
/// world space with the chain rule on the (affine) index-from-world Jacobian, so anisotropic,
/// rotated and sheared voxels are handled exactly:
///   g_w = J^T g_i,  H_w = J^T H_i J,  J = d(index)/d(world).
/// No allocation, exception or virtual call per probe.
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <variant>
#include <vector>

#include "curvature/kernel.h"

namespace curvflow::curvature {

/// @brief Which derivatives a probe must compute (each implies the ones before it).
enum class Need : std::uint8_t { Value = 0, Gradient = 1, Hessian = 2 };

/// @brief Probe result flags (bitwise OR).
enum ProbeFlag : std::uint32_t {
    kProbeOk = 0,
    kOutsideBand = 1u << 0,    ///< some voxel of the footprint is inactive (narrow-band edge)
    kSmallGradient = 1u << 1,  ///< |g| below the threshold: normal and curvature undefined
};

/// @brief A measurement, all in world space.
struct Sample {
    double value = 0.0;
    Eigen::Vector3d gradient = Eigen::Vector3d::Zero();
    Eigen::Matrix3d hessian = Eigen::Matrix3d::Zero();
    std::uint32_t flags = kProbeOk;
};

/// @brief Up to four samples side by side, each component in one aligned row of four lanes
/// (structure of arrays): what ProbeT::atWorld4 gives and evaluateBlock reads, so that four
/// evaluations run in vectors without moving values lane by lane out of Samples.
struct SampleBlock {
    static constexpr int kLanes = 4;
    alignas(32) double value[kLanes] = {};
    alignas(32) double gradient[3][kLanes] = {};
    alignas(32) double hessian[6][kLanes] = {};  ///< xx, xy, xz, yy, yz, zz (symmetric)
    std::uint32_t flags[kLanes] = {};
    int count = 0;  ///< lanes in use, from 0

    /// Lane l as a Sample, and the reverse.
    Sample sample(int l) const;
    void set(int l, const Sample& s);
};

/// @brief A grid's leaves in a flat array over their bounding box, so that a probe finds the
/// leaf holding a voxel by an index computation and one load instead of a tree walk (about a
/// third of a fetch on dense volumes, where each new cell of a sweep meets new leaves).
/// Immutable once built: build one per grid and share it among every probe of that grid
/// (ProbeT::setLeafTable; measureTable does). The grid must outlive it and not change.
/// No table is kept (empty()) when the box (with its empty layer, strideX()) would have more
/// than kMaxCells leaf cells, or fewer than one in kMinFill of them hold a leaf (sparse narrow
/// bands of large scenes): probes then walk the tree as without one.
class LeafTable {
public:
    /// A leaf's buffer and value mask.
    struct Entry {
        const float* data = nullptr;  ///< nullptr: no leaf at this cell (tile or background)
        /// the mask's words as bytes (byte 8 x + y: the z-bits of row x, y); nullptr: every
        /// voxel of the leaf is active
        const std::uint8_t* activeBytes = nullptr;
        /// activeBytes, or 64 bytes of 0xFF where that is nullptr (set wherever data is), so
        /// that a mask reads without a branch
        const std::uint8_t* maskBytes = nullptr;
        /// Bit (dx | dy << 1 | dz << 2), dx, dy, dz in {0, 1}: the cell at that offset from
        /// this one holds a leaf (present) / a leaf with every voxel active (dense); bit 0 is
        /// this cell. A footprint's leaves are complete (dense) when the bits of the offsets it
        /// reaches are all set, a test of one byte instead of one per leaf.
        std::uint8_t present = 0, dense = 0;
    };
    static constexpr std::size_t kMaxCells = std::size_t(1) << 20;  ///< 16 MiB of entries
    static constexpr std::size_t kMinFill = 64;

    explicit LeafTable(const openvdb::FloatGrid& grid);
    const openvdb::FloatGrid& grid() const { return *mGrid; }
    bool empty() const { return mEntries.empty(); }
    /// @brief The entry of the leaf whose origin is `origin` (leaf-aligned), or nullptr when
    /// the table has no such cell (outside the box, or no table).
    const Entry* find(const openvdb::Coord& origin) const {
        // in 64 bits: a cell below the box wraps to a huge index, and nothing overflows
        auto cell = [&](int a) {
            return std::uint64_t(std::int64_t(origin[a]) - std::int64_t(mLo[a])) >> 3;
        };
        const std::uint64_t i = cell(0), j = cell(1), k = cell(2);
        if (i >= mDim[0] || j >= mDim[1] || k >= mDim[2]) return nullptr;
        return &mEntries[(std::size_t(i) * mDim[1] + j) * mDim[2] + k];
    }
    /// @brief Entries per leaf step along x and along y (along z: 1). The box ends with a
    /// layer of empty cells past its last leaf on each axis, so that the +x, +y and +z
    /// neighbours of an entry that holds a leaf are entries too (e + strideX() and so on).
    std::size_t strideX() const { return std::size_t(mDim[1]) * mDim[2]; }
    std::size_t strideY() const { return mDim[2]; }

private:
    const openvdb::FloatGrid* mGrid;
    openvdb::Coord mLo{0};
    unsigned mDim[3] = {0, 0, 0};
    std::vector<Entry> mEntries;
};

/// @brief Probe of fixed support S (template so every loop has a fixed length).
/// @note Not thread-safe: one per thread (it owns a ValueAccessor, an S^3 cache and the
/// last leaves it read). The grid must not change while a probe of it is in use.
template <int S>
class ProbeT {
public:
    /// @throw ConfigError when the filter set's support exceeds S, or the transform is not affine
    ProbeT(const openvdb::FloatGrid& grid, const FilterSet& filters);

    /// @brief Measure at an index-space point. Never throws; flags report problems.
    Sample atIndex(const Eigen::Vector3d& xIndex, Need need);
    /// @brief Measure at a world-space point (world units).
    Sample atWorld(const Eigen::Vector3d& xWorld, Need need);
    /// @brief atWorld at `count` points (0 to 4; more are not probed), into lanes 0 ..
    /// count - 1 of `out`: the same values bit for bit, without a Sample per point
    /// (measureTable's path).
    void atWorld4(const Eigen::Vector3d* const* xWorld, int count, Need need, SampleBlock& out);

    static constexpr int support() { return S; }
    static constexpr int radius() { return S / 2; }
    const openvdb::FloatGrid& grid() const { return *mGrid; }
    const FilterSet& filters() const { return mFilters; }
    /// @brief |g| (world) at or below this sets kSmallGradient. Default 1e-9 (world units).
    void setGradientThreshold(double t) { mGradientThreshold = t; }
    double gradientThreshold() const { return mGradientThreshold; }
    /// @brief d(index)/d(world) of the grid's affine map (the chain-rule Jacobian).
    const Eigen::Matrix3d& indexFromWorldJacobian() const { return mJ; }
    /// @brief Index-space position of a world point.
    Eigen::Vector3d indexFromWorld(const Eigen::Vector3d& xWorld) const {
        return mJ * xWorld + mIndexOffset;
    }
    /// @brief Bounds on the filtered value at every point of the lattice cell containing
    /// xIndex: with m, M the footprint's smallest and largest voxel value and L the value
    /// kernel's largest 3D absolute weight sum (1 for non-negative kernels),
    ///   value in [mid - L (M - m)/2, mid + L (M - m)/2],  mid = (m + M)/2.
    /// Fetches (and caches) the footprint like atIndex; `flags` gets kOutsideBand likewise.
    /// @return false (no bound) when the value kernel is not a partition of unity, the point
    /// is absurdly far, or the footprint holds a NaN.
    bool cellValueBounds(const Eigen::Vector3d& xIndex, double& lo, double& hi,
                         std::uint32_t& flags);
    /// @brief L of cellValueBounds (a rigorous upper bound); 0 when it gives no bounds.
    double valueAbsWeightSum() {
        if (mValueL1 < 0.0) mValueL1 = valueBoundFactor(mTable[0]);  // once, on first use
        return mValueL1;
    }
    /// @brief Number of S^3 neighbourhood fetches so far (probes in a cached cell fetch none).
    std::uint64_t fetchCount() const { return mFetches; }
    /// @brief How many of those read every leaf of the footprint from the leaf table by the
    /// branch-free AVX2 path (fetchFromTable); the others took the general one.
    std::uint64_t tableFetchCount() const { return mTableFetches; }
    /// @brief Find leaves in `table` (built from this probe's grid; nullptr: walk the tree).
    /// The samples are the same bit for bit either way, only faster. @throw ConfigError when
    /// the table is of another grid
    void setLeafTable(const LeafTable* table);
    /// @brief Use the AVX2 + FMA contraction (default: when the CPU has both). The two paths
    /// agree to round-off (a test holds them to 1e-12 relative); off gives the portable
    /// scalar loops, e.g. for an A/B benchmark. Has no effect where the CPU lacks AVX2.
    void setVectorized(bool on) { mVectorized = on && cpuHasAvx2Fma(); }
    bool vectorized() const { return mVectorized; }
    /// @brief Whether this CPU runs the vectorized contraction (x86-64 with AVX2 and FMA).
    static bool cpuHasAvx2Fma();

    /// Highest polynomial degree a kernel piece may have.
    static constexpr int kMaxDegree = 15;
    /// Length of a z-row of the cached cube: S rounded up to whole 4-double vectors (S = 2
    /// stays 2). The padding holds zeros, and so do the z-weights there.
    static constexpr int kRow = S <= 2 ? S : (S + 3) / 4 * 4;

private:
    /// One kernel as S weight polynomials, coefficient-major so Horner runs over all S weights
    /// at once: w[j](t) = sum_i c[i][j] t^i (zero columns pad a kernel narrower than S and the
    /// row up to kRow).
    struct WeightTable {
        int degree = 0;
        alignas(32) double c[kMaxDegree + 1][kRow] = {};
    };
    static void setTable(WeightTable& table, const Kernel1D& k);
    static double valueBoundFactor(const WeightTable& table);
    static void weights(const WeightTable& table, double t, double* w);
    void fetch(const openvdb::Coord& lo);
    /// fetch() without branches on the footprint's shape, when the leaf table holds every
    /// leaf of the footprint (the AVX2 path, kRow a multiple of 4). @return false, having
    /// fetched nothing, where it does not (a tile, the background, outside the table)
    bool fetchFromTable(const openvdb::Coord& lo);
    /// Index-space value and derivatives at xIndex (kDerivCount doubles: f, then the
    /// gradient, then the Hessian xx, xy, xz, yy, yz, zz, as `need` asks), and the cube's
    /// flags. @return false, leaving d unset, for a point absurdly far (kOutsideBand)
    bool indexDerivatives(const Eigen::Vector3d& xIndex, Need need, double* d,
                          std::uint32_t& flags);
    /// The chain rule to world space: gradient g[0..2] and Hessian h[0..5] (xx, xy, xz, yy,
    /// yz, zz) at stride `stride` from indexDerivatives' d; @return kSmallGradient or 0.
    std::uint32_t toWorld(const double* d, Need need, double* g, double* h, int stride) const;
    /// Where xIndex falls: the footprint's first voxel lo and the offsets t in the cell.
    /// @return false for a point absurdly far (or not finite)
    static bool locate(const Eigen::Vector3d& xIndex, double (&t)[3], openvdb::Coord& lo);
    /// The per-axis weights w[order][axis][j] at offsets t, orders 0 .. maxOrder.
    void weightsAt(const double (&t)[3], int maxOrder, double (&w)[3][3][kRow]) const;
    /// The contraction of `cube` with the weights: indexDerivatives' d.
    void contract(const double* cube, const double (&w)[3][3][kRow], int order, double* d) const;
    void contractScalar(const double* cube, const double (&w)[3][3][kRow], int order, double* d) const;
    void contractAvx2(const double* cube, const double (&w)[3][3][kRow], int order, double* d) const;
    /// The leaf holding a voxel, or the tile/background value there. A leaf's z-run of row
    /// (lx, ly) starts at data + ((lx << 6) | (ly << 3)), and its active bits are byte
    /// (lx << 3 | ly) of activeBytes (nullptr: all active); a tile (data nullptr) reads as
    /// its one row tileRow, with the mask byte tileActive, for every (lx, ly).
    struct LeafSlot {
        openvdb::Coord origin;
        const float* data = nullptr;
        const std::uint8_t* activeBytes = nullptr;
        bool dense = false, valid = false;  // dense: every voxel active
        float tileRow[8] = {};
        std::uint8_t tileActive = 0;
    };
    /// Cached by leaf-index parity: the up to 8 leaves of one footprint never collide.
    /// `origin` must be leaf-aligned. The hit is inline; a miss calls fillSlot.
    const LeafSlot& leafSlot(const openvdb::Coord& origin) {
        const int k = ((origin[0] >> 3) & 1) | (((origin[1] >> 3) & 1) << 1) |
                      (((origin[2] >> 3) & 1) << 2);
        LeafSlot& slot = mLeafSlots[k];
        if (slot.valid && slot.origin == origin) return slot;
        fillSlot(slot, origin);
        return slot;
    }
    void fillSlot(LeafSlot& slot, const openvdb::Coord& origin);
    LeafSlot mLeafSlots[8];
    /// Copy the footprint's S x S z-rows, NZ of each from the first leaf along z and S - NZ
    /// from the next, each by copyRow(dst, rowA, rowB, z0) (the rows' leaf z-runs and the
    /// first z in rowA); @return whether every voxel copied is active.
    template <int NZ, class CopyRow>
    bool fetchRows(const openvdb::Coord& lo, const LeafSlot* const (&slots)[2][2][2],
                   bool checkMasks, CopyRow copyRow);
    /// fetchRows with each row converted to doubles by AVX2 (the same values).
    template <int NZ>
    bool fetchRowsAvx2(const openvdb::Coord& lo, const LeafSlot* const (&slots)[2][2][2],
                       bool checkMasks);

    const openvdb::FloatGrid* mGrid = nullptr;
    const LeafTable* mLeafTable = nullptr;
    FilterSet mFilters;
    openvdb::FloatGrid::ConstAccessor mAccessor;
    WeightTable mTable[3];                      // value, d1, d2
    Eigen::Matrix3d mJ;                         // d(index)/d(world)
    Eigen::Vector3d mIndexOffset;               // index = mJ * world + mIndexOffset
    bool mJDiagonal = false;                    // axis-aligned voxels: the short chain rule
    double mGradientThreshold = 1e-9;
    std::uint64_t mFetches = 0, mTableFetches = 0;
    openvdb::Coord mCachedLo{std::numeric_limits<int>::max()};
    bool mCubeAllActive = true;
    bool mCubeRangeValid = false;               // mCubeMin/Max describe the cached cube
    double mCubeMin = 0.0, mCubeMax = 0.0;
    bool mCubeHasNaN = false;
    double mValueL1 = -1.0;                     // cellValueBounds' L (0: none; < 0: not yet)
    bool mVectorized = cpuHasAvx2Fma();
    /// Cached footprints, [x][y][z], z fastest (the leaf buffer's order); mCubeSlot is the one
    /// fetched last (mCachedLo's). atWorld4 fetches its up to four points' footprints into
    /// slots of their own before it contracts any, so four slots never overwrite one in use.
    static constexpr int kCubeSlots = 4;
    alignas(32) double mCubes[kCubeSlots][S * S * kRow];
    int mCubeSlot = 0;
};

extern template class ProbeT<2>;
extern template class ProbeT<4>;
extern template class ProbeT<6>;
extern template class ProbeT<8>;

/// @brief Support chosen at runtime from the filter set: dispatch once per tile or leaf range,
/// then loop on the concrete ProbeT<S>.
class Probe {
public:
    Probe(const openvdb::FloatGrid& grid, const FilterSet& filters);  ///< @throw ConfigError
    /// @brief Call f(ProbeT<S>&) for the concrete probe.
    template <class F>
    decltype(auto) visit(F&& f) {
        return std::visit([&](auto& p) -> decltype(auto) { return f(p); }, mProbe);
    }
    int support() const;
    int radius() const { return support() / 2; }
    /// @brief ProbeT::setLeafTable.
    void setLeafTable(const LeafTable* table) {
        visit([&](auto& p) { p.setLeafTable(table); });
    }

private:
    std::variant<ProbeT<2>, ProbeT<4>, ProbeT<6>, ProbeT<8>> mProbe;
};

}  // namespace curvflow::curvature
