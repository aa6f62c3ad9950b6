// SPDX-License-Identifier: Apache-2.0
/// @file curvature/probe.h
/// @brief Continuous value, gradient and Hessian of an openvdb::FloatGrid at any world point,
/// by separable convolution with a FilterSet (paper Sec. 4; docs/curvature.md).
///
/// A probe of support S at the world point x_w takes four steps:
///   locate    x = J x_w + o (index space; J = d(index)/d(world) of the grid's affine map),
///             i0 = floor(x), t = x - i0 in [0, 1)^3: the footprint is the S^3 voxels
///             i0 + j, j in [1 - S/2, S/2]^3;
///   weights   per axis a and derivative order k (the value, d1 and d2 kernels of the filter
///             set), the S weights w_k,a[j] = k_k(t_a - j), by Horner on the kernel's pieces;
///   contract  d = sum_xyz w_kx,x[x] w_ky,y[y] w_kz,z[z] f[x][y][z] for each index-space
///             derivative (kx, ky, kz): f, f_x, f_y, f_z, f_xx, f_xy, f_xz, f_yy, f_yz, f_zz;
///   toWorld   the chain rule on the affine map: g_w = J^T g_i, H_w = J^T H_i J, exact for
///             anisotropic, rotated and sheared voxels.
/// The footprint is fetched from the leaf buffers as doubles once per lattice cell and reused
/// by every probe in that cell (curvature/probe_fetch.h). No allocation, exception or virtual
/// call per probe.
///
/// The weights, the contraction, atWorld4's locate and the fetch's row copies are lane
/// kernels (curvature/util/lanes.h), instantiated plainly and for AVX2: a probe reads
/// simd::active() once, when it is constructed, and runs that instantiation for its
/// lifetime. Both give the same bits.
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>
#include <cstdint>
#include <variant>

#include "curvature/kernel.h"
#include "curvature/leaf_table.h"
#include "curvature/probe_fetch.h"
#include "curvature/util/simd.h"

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
    /// @brief The instantiation of the vector kernels this probe runs (simd::active() when
    /// it was constructed).
    simd::Isa isa() const { return mAvx2 ? simd::Isa::Avx2 : simd::Isa::Scalar; }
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
    std::uint64_t fetchCount() const { return mFetch.fetchCount(); }
    /// @brief How many of those found every leaf of the footprint in the leaf table; the
    /// others walked the tree.
    std::uint64_t tableFetchCount() const { return mFetch.tableFetchCount(); }
    /// @brief Find leaves in `table` (built from this probe's grid; nullptr: walk the tree).
    /// The samples are the same bit for bit either way. @throw ConfigError when the table
    /// is of another grid
    void setLeafTable(const LeafTable* table);

    /// Highest polynomial degree a kernel piece may have.
    static constexpr int kMaxDegree = 15;

private:
    static constexpr int kRow = probe_detail::rowLength(S);
    /// One kernel as S weight polynomials, coefficient-major so Horner runs over all S weights
    /// at once: w[j](t) = sum_i c[i][j] t^i (zero columns pad a kernel narrower than S and the
    /// row up to kRow).
    struct WeightTable {
        int degree = 0;
        alignas(32) double c[kMaxDegree + 1][kRow] = {};
    };
    /// The weights of every order and axis: [order][axis][j], rows padded with zeros to kRow.
    using Weights = double[3][3][kRow];

    // ---- the four steps ----
    /// Where xIndex falls: the footprint's first voxel lo = floor(x) - (S/2 - 1) and the
    /// offsets t = x - floor(x) in the cell. @return false for a point absurdly far (or not
    /// finite)
    static bool locate(const Eigen::Vector3d& xIndex, double (&t)[3], openvdb::Coord& lo);
    /// The per-axis weights w[order][axis][j] at offsets t, orders 0 .. maxOrder.
    void weights(const double (&t)[3], int maxOrder, Weights& w) const;
    /// The index-space derivatives d[0..10) (f, the gradient, then the Hessian xx, xy, xz,
    /// yy, yz, zz, as far as `order` asks) of `cube` with the weights.
    void contract(const double* cube, const Weights& w, int order, double* d) const;
    /// The chain rule to world space: gradient g[0..2] and Hessian h[0..5] (xx, xy, xz, yy,
    /// yz, zz) at stride `stride` from contract's d; @return kSmallGradient or 0.
    std::uint32_t toWorld(const double* d, Need need, double* g, double* h, int stride) const;

    /// locate, fetch, weights and contract at one point; the footprint's flags. @return
    /// false, leaving d unset, for a point absurdly far (kOutsideBand)
    bool indexDerivatives(const Eigen::Vector3d& xIndex, Need need, double* d,
                          std::uint32_t& flags);
    static void setTable(WeightTable& table, const Kernel1D& k);
    static double valueBoundFactor(const WeightTable& table);

    const openvdb::FloatGrid* mGrid = nullptr;
    FilterSet mFilters;
    bool mAvx2 = false;                         // the AVX2 instantiation of the kernels
    WeightTable mTable[3];                      // value, d1, d2
    Eigen::Matrix3d mJ;                         // d(index)/d(world)
    Eigen::Vector3d mIndexOffset;               // index = mJ * world + mIndexOffset
    bool mJDiagonal = false;                    // axis-aligned voxels: the short chain rule
    double mGradientThreshold = 1e-9;
    double mValueL1 = -1.0;                     // cellValueBounds' L (0: none; < 0: not yet)
    probe_detail::FootprintCache<S> mFetch;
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
