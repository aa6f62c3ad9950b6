// SPDX-License-Identifier: Apache-2.0
/// @file curvature/probe.cc
/// @brief The probe's maths (curvature/probe.h): locate, weights, contraction, chain rule;
/// the footprint fetch is curvature/probe_fetch.cc.
///
/// The weights, the contraction and the four-point locate are lane kernels written once
/// (curvature/util/lanes.h) and instantiated plainly and for AVX2. This file is compiled with
/// -ffp-contract=off (CMakeLists.txt, curvflow_exact_fp): the only fused multiply-adds are
/// the explicit simd::fma calls, which the plain instantiation computes with std::fma,
/// so the two instantiations round alike and give the same bits.
///
/// The contraction runs x -> y -> z over z-rows held as 4-double lanes: the x and y weights
/// are broadcast, so every step is a vertical multiply-add, and only the last dot products
/// along z reduce across a lane. Multiply-adds per probe (S = support, D = kernel degree):
///   weights: 3 axes x (value + d1 + d2 as needed) x S x D       (Horner)
///   Need::Value:    S^3 + S^2 + S
///   Need::Gradient: 2 S^3 + 3 S^2 + 4 S
///   Need::Hessian:  3 S^3 + 6 S^2 + 10 S
/// For S = 4 (cubic, D = 3): Hessian 328 + weights 108 = 436 multiply-adds; then 3 + 27 more
/// for the chain rule g = J^T g_i (when the map is not a pure scale), H = J^T H_i J.
/// Rows of S = 2 are two doubles, too short for a lane: there both instantiations contract
/// z -> y -> x in scalars, without fused operations.
#include "curvature/probe.h"

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "curvature/util/error.h"
#include "curvature/util/lanes.h"
#include "curvature/util/math.h"

namespace curvflow::curvature {

namespace {

/// worldFromIndex of a grid as (A, t): xWorld = A xIndex + t. @throw ConfigError if not affine
void affineOf(const openvdb::FloatGrid& grid, Eigen::Matrix3d& A, Eigen::Vector3d& t) {
    const openvdb::math::Transform& xform = grid.transform();
    CF_CHECK(ConfigError, xform.isLinear(), "grid '", grid.getName(),
             "': the probe needs an affine index-to-world map, got map type '", xform.mapType(),
             "' [hint: resample onto a linear transform]");
    const openvdb::math::AffineMap::Ptr affine = xform.baseMap()->getAffineMap();
    const openvdb::math::Mat4d m = affine->getMat4();  // row-vector convention: w = i * m
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) A(r, c) = m(c, r);
        t[r] = m(3, r);
    }
    CF_CHECK(ConfigError, std::abs(A.determinant()) > 0.0, "grid '", grid.getName(),
             "': singular index-to-world map");
}

using probe_detail::rowLength;

/// Beyond any grid: points farther out are not probed (and floor() cannot overflow an int).
constexpr double kFar = 1e9;

// Derivative slots of a contraction: index-space f and its first and second partials.
enum : int { kF = 0, kFx, kFy, kFz, kFxx, kFxy, kFxz, kFyy, kFyz, kFzz, kDerivCount };

/// Horner over the KR weights of one kernel at t, unfused (the padding columns give 0).
template <int KR>
CURVFLOW_INLINE void hornerRow(const double (*c)[KR], int degree, double t, double* w) {
    for (int j = 0; j < KR; ++j) w[j] = c[degree][j];
    for (int i = degree - 1; i >= 0; --i) {
        for (int j = 0; j < KR; ++j) w[j] = w[j] * t + c[i][j];
    }
}

// ---- lane kernels ----

/// The weights of the kernels tables[0 .. maxOrder] (value, d1, d2) at the three axes'
/// offsets t[0..2]: w[o][a][j] = sum_i c[i][j] t_a^i by Horner, in lanes with one fused
/// multiply-add per step (the three axes interleaved: independent chains); S = 2 rows by
/// hornerRow.
template <class Isa, int KR, class Table>
CURVFLOW_INLINE void weightsKernel(const Table (&tables)[3], int maxOrder, const double (&t)[3],
                                   double (&w)[3][3][KR]) {
    using namespace simd;
    if constexpr (KR % 4 != 0) {
        for (int o = 0; o <= maxOrder; ++o) {
            for (int a = 0; a < 3; ++a) hornerRow<KR>(tables[o].c, tables[o].degree, t[a], w[o][a]);
        }
    } else {
        constexpr int NV = KR / 4;
        const D4 tv[3] = {broadcastFor<Isa>(&t[0]), broadcastFor<Isa>(&t[1]),
                          broadcastFor<Isa>(&t[2])};
        for (int o = 0; o <= maxOrder; ++o) {
            const double (*c)[KR] = tables[o].c;
            const int degree = tables[o].degree;
            D4 acc[3][NV];
            for (int a = 0; a < 3; ++a) {
                for (int v = 0; v < NV; ++v) acc[a][v] = loadD4(c[degree] + 4 * v);
            }
            for (int i = degree - 1; i >= 0; --i) {
                for (int v = 0; v < NV; ++v) {
                    const D4 ci = loadD4(c[i] + 4 * v);
                    for (int a = 0; a < 3; ++a) acc[a][v] = fma<Isa>(acc[a][v], tv[a], ci);
                }
            }
            for (int a = 0; a < 3; ++a) {
                for (int v = 0; v < NV; ++v) store(w[o][a] + 4 * v, acc[a][v]);
            }
        }
    }
}

/// [x0 + x1, y0 + y1, x2 + x3, y2 + y3]: the pairs a horizontal add (vhaddpd) sums.
CURVFLOW_INLINE simd::D4 pairSums(simd::D4 x, simd::D4 y) {
    return __builtin_shufflevector(x, y, 0, 4, 2, 6) + __builtin_shufflevector(x, y, 1, 5, 3, 7);
}

/// [sum a, sum b, sum c, sum d], each as (x0 + x1) + (x2 + x3).
CURVFLOW_INLINE simd::D4 sum4(simd::D4 a, simd::D4 b, simd::D4 c, simd::D4 d) {
    const simd::D4 ab = pairSums(a, b), cd = pairSums(c, d);
    return __builtin_shufflevector(ab, cd, 0, 1, 4, 5) + __builtin_shufflevector(ab, cd, 2, 3, 6, 7);
}

/// sum_v t[v] * wz[4 v .. 4 v + 4), lane by lane: the NV lanes of a z-row folded into one.
template <class Isa, int NV>
CURVFLOW_INLINE simd::D4 fold(const simd::D4* t, const double* wz) {
    simd::D4 p = t[0] * simd::loadD4(wz);
    for (int v = 1; v < NV; ++v) p = simd::fma<Isa>(t[v], simd::loadD4(wz + 4 * v), p);
    return p;
}

/// The S = 2 contraction: z, then y, then x, in scalars, each sum from 0 in index order.
/// Derivative (kx, ky, kz) of slot m is kOrders[m].
template <int S, int ORDER>
CURVFLOW_INLINE void contractRows(const double* cube, const double (&w)[3][3][S], double* d) {
    constexpr int kOrders[kDerivCount][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1},
                                             {2, 0, 0}, {1, 1, 0}, {1, 0, 1}, {0, 2, 0},
                                             {0, 1, 1}, {0, 0, 2}};
    constexpr int kSlots = ORDER == 0 ? 1 : ORDER == 1 ? 4 : kDerivCount;
    // z: the z-row dot products per z-order; y: the lines (ky, kz) each slot needs
    double zDot[ORDER + 1][S][S];
    for (int kz = 0; kz <= ORDER; ++kz) {
        for (int x = 0; x < S; ++x) {
            for (int y = 0; y < S; ++y) {
                const double* c = cube + (x * S + y) * S;
                double s = 0.0;
                for (int z = 0; z < S; ++z) s += w[kz][2][z] * c[z];
                zDot[kz][x][y] = s;
            }
        }
    }
    for (int m = 0; m < kSlots; ++m) {
        const int kx = kOrders[m][0], ky = kOrders[m][1], kz = kOrders[m][2];
        double f = 0.0;
        for (int x = 0; x < S; ++x) {
            double line = 0.0;
            for (int y = 0; y < S; ++y) line += w[ky][1][y] * zDot[kz][x][y];
            f += w[kx][0][x] * line;
        }
        d[m] = f;
    }
}

/// The contraction x -> y -> z of `cube` (S x S z-rows of KR doubles) for derivatives up to
/// ORDER: contract's d.
template <class Isa, int S, int ORDER>
CURVFLOW_INLINE void contractKernel(const double* cube, const double (&w)[3][3][rowLength(S)],
                                    double* d) {
    using namespace simd;
    constexpr int KR = rowLength(S);
    if constexpr (KR % 4 != 0) {
        contractRows<S, ORDER>(cube, w, d);
    } else {
        constexpr int NV = KR / 4;
        const D4 zero = {};
        D4 t00[NV], t10[NV], t20[NV], t01[NV], t11[NV], t02[NV];  // t_yz: y- and z-orders
        for (int v = 0; v < NV; ++v) t00[v] = t10[v] = t20[v] = t01[v] = t11[v] = t02[v] = zero;
        for (int y = 0; y < S; ++y) {
            D4 a0[NV], a1[NV], a2[NV];  // x-contracted z-rows of this y, per x-order
            for (int v = 0; v < NV; ++v) a0[v] = a1[v] = a2[v] = zero;
            for (int x = 0; x < S; ++x) {
                const double* row = cube + (x * S + y) * KR;
                // orders above ORDER: not computed
                const D4 b0 = broadcastFor<Isa>(&w[0][0][x]);
                const D4 b1 = ORDER >= 1 ? broadcastFor<Isa>(&w[1][0][x]) : zero;
                const D4 b2 = ORDER >= 2 ? broadcastFor<Isa>(&w[2][0][x]) : zero;
                for (int v = 0; v < NV; ++v) {
                    const D4 c = loadD4(row + 4 * v);
                    a0[v] = fma<Isa>(b0, c, a0[v]);
                    if constexpr (ORDER >= 1) a1[v] = fma<Isa>(b1, c, a1[v]);
                    if constexpr (ORDER >= 2) a2[v] = fma<Isa>(b2, c, a2[v]);
                }
            }
            const D4 y0 = broadcastFor<Isa>(&w[0][1][y]);
            const D4 y1 = ORDER >= 1 ? broadcastFor<Isa>(&w[1][1][y]) : zero;
            const D4 y2 = ORDER >= 2 ? broadcastFor<Isa>(&w[2][1][y]) : zero;
            for (int v = 0; v < NV; ++v) {
                t00[v] = fma<Isa>(y0, a0[v], t00[v]);
                if constexpr (ORDER >= 1) {
                    t10[v] = fma<Isa>(y0, a1[v], t10[v]);
                    t01[v] = fma<Isa>(y1, a0[v], t01[v]);
                }
                if constexpr (ORDER >= 2) {
                    t20[v] = fma<Isa>(y0, a2[v], t20[v]);
                    t11[v] = fma<Isa>(y1, a1[v], t11[v]);
                    t02[v] = fma<Isa>(y2, a0[v], t02[v]);
                }
            }
        }
        // z: lane-wise products with the z-weights, then four horizontal sums at a time
        const double* wz0 = w[0][2];
        const double* wz1 = w[1][2];
        const double* wz2 = w[2][2];
        alignas(32) double r[12];
        if constexpr (ORDER == 0) {
            store(r, sum4(fold<Isa, NV>(t00, wz0), zero, zero, zero));
            d[kF] = r[0];
        } else if constexpr (ORDER == 1) {
            store(r, sum4(fold<Isa, NV>(t00, wz0), fold<Isa, NV>(t10, wz0), fold<Isa, NV>(t01, wz0),
                          fold<Isa, NV>(t00, wz1)));
            d[kF] = r[0]; d[kFx] = r[1]; d[kFy] = r[2]; d[kFz] = r[3];
        } else {
            store(r, sum4(fold<Isa, NV>(t00, wz0), fold<Isa, NV>(t10, wz0), fold<Isa, NV>(t01, wz0),
                          fold<Isa, NV>(t00, wz1)));
            store(r + 4, sum4(fold<Isa, NV>(t20, wz0), fold<Isa, NV>(t11, wz0), fold<Isa, NV>(t10, wz1),
                              fold<Isa, NV>(t02, wz0)));
            store(r + 8, sum4(fold<Isa, NV>(t01, wz1), fold<Isa, NV>(t00, wz2), zero, zero));
            d[kF] = r[0]; d[kFx] = r[1]; d[kFy] = r[2]; d[kFz] = r[3];
            d[kFxx] = r[4]; d[kFxy] = r[5]; d[kFxz] = r[6]; d[kFyy] = r[7];
            d[kFyz] = r[8]; d[kFzz] = r[9];
        }
    }
}

/// locate() of four points at once (lanes from `count` on repeat point 0): the index position
/// J x + offset as ((p0 + p1) + p2) + offset with p_k = J(a, k) x_k, none fused, then floor
/// and the cell offsets t; lo = floor - lead. That is the order of Eigen's J x (atWorld) in
/// the portable build for the x and y rows; its z row sums p0 + (p1 + p2), so the two agree
/// bit for bit where that row has at most two non-zeros (axis-aligned maps, and shears and
/// rotations within the x-y plane).
/// @return the placed lanes as bits (finite and within kFar of the origin on every axis)
template <class Isa>
CURVFLOW_INLINE unsigned locate4Kernel(const Eigen::Matrix3d& J, const Eigen::Vector3d& offset,
                                       const Eigen::Vector3d* const* x, int count, int lead,
                                       double (&t)[3][4], int (&lo)[3][4]) {
    using namespace simd;
    const Eigen::Vector3d* p[4];
    for (int l = 0; l < 4; ++l) p[l] = x[l < count ? l : 0];
    D4 X[3];
    for (int k = 0; k < 3; ++k) X[k] = joinD4((*p[0])[k], (*p[1])[k], (*p[2])[k], (*p[3])[k]);
    L4 inside = ~L4{};
    for (int a = 0; a < 3; ++a) {
        D4 xi = broadcastFor<Isa>(&J(a, 0)) * X[0];
        xi = xi + broadcastFor<Isa>(&J(a, 1)) * X[1];
        xi = xi + broadcastFor<Isa>(&J(a, 2)) * X[2];
        xi = xi + broadcastFor<Isa>(&offset[a]);
        const L4 in = abs(xi) < D4{kFar, kFar, kFar, kFar};
        inside &= in;
        // floor of the lanes in range only (the others are not placed)
        const I4 i0 = floorToI4<Isa>(blend<Isa>(in, xi, D4{}));
        // t = x - double(i0), as locate() (x = -0 gives t = -0 there too)
        store(t[a], xi - toDoubleFor<Isa>(i0));
        const I4 first = i0 - (I4{} + lead);
        std::memcpy(lo[a], &first, sizeof first);
    }
    return bitsOfMask(inside);
}

// The two instantiations of each kernel; the plain one out of line like the AVX2 one, so
// that the caller stays small.
template <int KR, class Table>
__attribute__((noinline)) void weightsPlain(const Table (&tables)[3], int maxOrder,
                                            const double (&t)[3], double (&w)[3][3][KR]) {
    weightsKernel<simd::Plain, KR>(tables, maxOrder, t, w);
}
template <int S>
__attribute__((noinline)) void contractPlain(const double* cube,
                                             const double (&w)[3][3][rowLength(S)], int order,
                                             double* d) {
    switch (order) {
        case 0: contractKernel<simd::Plain, S, 0>(cube, w, d); return;
        case 1: contractKernel<simd::Plain, S, 1>(cube, w, d); return;
        default: contractKernel<simd::Plain, S, 2>(cube, w, d); return;
    }
}
__attribute__((noinline)) unsigned locate4Plain(const Eigen::Matrix3d& J,
                                                const Eigen::Vector3d& offset,
                                                const Eigen::Vector3d* const* x, int count,
                                                int lead, double (&t)[3][4], int (&lo)[3][4]) {
    return locate4Kernel<simd::Plain>(J, offset, x, count, lead, t, lo);
}
#if CURVFLOW_X86
template <int KR, class Table>
CURVFLOW_TARGET_AVX2 void weightsAvx2(const Table (&tables)[3], int maxOrder,
                                      const double (&t)[3], double (&w)[3][3][KR]) {
    weightsKernel<simd::Avx2, KR>(tables, maxOrder, t, w);
}
template <int S>
CURVFLOW_TARGET_AVX2 void contractAvx2(const double* cube, const double (&w)[3][3][rowLength(S)],
                                       int order, double* d) {
    switch (order) {
        case 0: contractKernel<simd::Avx2, S, 0>(cube, w, d); return;
        case 1: contractKernel<simd::Avx2, S, 1>(cube, w, d); return;
        default: contractKernel<simd::Avx2, S, 2>(cube, w, d); return;
    }
}
CURVFLOW_TARGET_AVX2 unsigned locate4Avx2(const Eigen::Matrix3d& J, const Eigen::Vector3d& offset,
                                          const Eigen::Vector3d* const* x, int count, int lead,
                                          double (&t)[3][4], int (&lo)[3][4]) {
    return locate4Kernel<simd::Avx2>(J, offset, x, count, lead, t, lo);
}
#endif

}  // namespace

// ---- set-up ----

template <int S>
void ProbeT<S>::setTable(WeightTable& table, const Kernel1D& k) {
    const int ks = k.support();
    CF_CHECK(ConfigError, ks <= S && ks % 2 == 0, "kernel '", k.spec(), "' has support ", ks,
             ", more than the probe's ", S);
    CF_CHECK(ConfigError, k.degree() <= kMaxDegree, "kernel '", k.spec(), "' has degree ",
             k.degree(), ", more than the probe's limit ", kMaxDegree);
    table = WeightTable{};
    table.degree = k.degree();
    const int pad = (S - ks) / 2;
    const int n = k.degree() + 1;
    const std::vector<double>& coef = k.coefficients();
    // Kernel1D::weights: weight idx (j = idx - ks/2 + 1) is piece p = ks - 1 - idx at u = t.
    for (int idx = 0; idx < ks; ++idx) {
        const int p = ks - 1 - idx;
        for (int i = 0; i < n; ++i) table.c[i][pad + idx] = coef[static_cast<std::size_t>(p) * n + i];
    }
}

template <int S>
double ProbeT<S>::valueBoundFactor(const WeightTable& table) {
    // Partition of unity: the S weight polynomials sum to the constant 1 (coefficient-wise).
    for (int i = 0; i <= table.degree; ++i) {
        double sum = 0.0;
        for (int j = 0; j < S; ++j) sum += table.c[i][j];
        if (std::abs(sum - (i == 0 ? 1.0 : 0.0)) > 1e-12) return 0.0;
    }
    // l(t) = sum_j |w_j(t)| on [0, 1]: its largest sample on a grid of N + 1 points plus the
    // largest change between grid points (Lipschitz bound sum_j sum_i i |c_ij| over half a
    // grid step) is a rigorous upper bound. The 3D weights are products: L = l^3.
    constexpr int kN = 4096;
    double lip = 0.0;
    for (int i = 1; i <= table.degree; ++i) {
        for (int j = 0; j < S; ++j) lip += i * std::abs(table.c[i][j]);
    }
    double l = 0.0;
    double w[kRow];
    for (int k = 0; k <= kN; ++k) {
        hornerRow<kRow>(table.c, table.degree, static_cast<double>(k) / kN, w);
        double sum = 0.0;
        for (int j = 0; j < S; ++j) sum += std::abs(w[j]);
        l = std::max(l, sum);
    }
    l += lip * 0.5 / kN;
    return l * l * l;
}

template <int S>
ProbeT<S>::ProbeT(const openvdb::FloatGrid& grid, const FilterSet& filters)
    : mGrid(&grid), mFilters(filters), mAvx2(simd::avx2()), mFetch(grid, isa()) {
    CF_CHECK(ConfigError, filters.support() <= S, "filter set '", filters.spec(), "' has support ",
             filters.support(), ", more than the probe's ", S);
    setTable(mTable[0], filters.value);
    setTable(mTable[1], filters.d1);
    setTable(mTable[2], filters.d2);
    Eigen::Matrix3d A;
    Eigen::Vector3d t;
    affineOf(grid, A, t);
    mJ = A.inverse();
    mIndexOffset = -(mJ * t);
    mJDiagonal = mJ(0, 1) == 0.0 && mJ(0, 2) == 0.0 && mJ(1, 0) == 0.0 && mJ(1, 2) == 0.0 &&
                 mJ(2, 0) == 0.0 && mJ(2, 1) == 0.0;
}

template <int S>
void ProbeT<S>::setLeafTable(const LeafTable* table) {
    CF_CHECK(ConfigError, table == nullptr || &table->grid() == mGrid,
             "probe: the leaf table is of another grid");
    mFetch.setLeafTable(table);
}

// ---- the four steps ----

template <int S>
bool ProbeT<S>::locate(const Eigen::Vector3d& xIndex, double (&t)[3], openvdb::Coord& lo) {
    if (!(std::abs(xIndex[0]) < kFar && std::abs(xIndex[1]) < kFar && std::abs(xIndex[2]) < kFar)) {
        return false;
    }
    // i0 = floor(x), t = x - i0; sample i0 + j has weight k(t - j), j = -S/2+1 .. S/2.
    for (int a = 0; a < 3; ++a) {
        const int i0 = static_cast<int>(floorToInt(xIndex[a]));
        t[a] = xIndex[a] - i0;  // exact: i0 = floor(x)
        lo[a] = i0 - S / 2 + 1;
    }
    return true;
}

template <int S>
void ProbeT<S>::weights(const double (&t)[3], int maxOrder, Weights& w) const {
#if CURVFLOW_X86
    if (mAvx2) return weightsAvx2<kRow>(mTable, maxOrder, t, w);
#endif
    weightsPlain<kRow>(mTable, maxOrder, t, w);
}

template <int S>
void ProbeT<S>::contract(const double* cube, const Weights& w, int order, double* d) const {
#if CURVFLOW_X86
    if (mAvx2) return contractAvx2<S>(cube, w, order, d);
#endif
    contractPlain<S>(cube, w, order, d);
}

template <int S>
std::uint32_t ProbeT<S>::toWorld(const double* d, Need need, double* g, double* h,
                                 int stride) const {
    const double fx = d[kFx], fy = d[kFy], fz = d[kFz];
    // chain rule to world: g_w = J^T g_i, H_w = J^T H_i J  (J = d(index)/d(world))
    if (mJDiagonal) {
        // axis-aligned voxels (scale maps, the common case): J diagonal, 9 + 6 multiplies
        const double jx = mJ(0, 0), jy = mJ(1, 1), jz = mJ(2, 2);
        g[0] = jx * fx;
        g[stride] = jy * fy;
        g[2 * stride] = jz * fz;
        if (need == Need::Hessian) {
            h[0] = jx * jx * d[kFxx];
            h[stride] = jx * jy * d[kFxy];
            h[2 * stride] = jx * jz * d[kFxz];
            h[3 * stride] = jy * jy * d[kFyy];
            h[4 * stride] = jy * jz * d[kFyz];
            h[5 * stride] = jz * jz * d[kFzz];
        }
    } else {
        const Eigen::Vector3d gi(fx, fy, fz);
        const Eigen::Vector3d gw = mJ.transpose() * gi;
        for (int i = 0; i < 3; ++i) g[i * stride] = gw[i];
        if (need == Need::Hessian) {
            Eigen::Matrix3d Hi;
            Hi << d[kFxx], d[kFxy], d[kFxz], d[kFxy], d[kFyy], d[kFyz], d[kFxz], d[kFyz], d[kFzz];
            const Eigen::Matrix3d Hw = mJ.transpose() * Hi * mJ;
            h[0] = Hw(0, 0);
            h[stride] = Hw(0, 1);
            h[2 * stride] = Hw(0, 2);
            h[3 * stride] = Hw(1, 1);
            h[4 * stride] = Hw(1, 2);
            h[5 * stride] = Hw(2, 2);
        }
    }
    const double g2 = g[0] * g[0] + g[stride] * g[stride] + g[2 * stride] * g[2 * stride];
    return g2 > mGradientThreshold * mGradientThreshold ? 0u : std::uint32_t(kSmallGradient);
}

// ---- probes ----

template <int S>
bool ProbeT<S>::indexDerivatives(const Eigen::Vector3d& xIndex, Need need, double* d,
                                 std::uint32_t& flags) {
    double t[3];
    openvdb::Coord lo;
    if (!locate(xIndex, t, lo)) {
        flags = kOutsideBand;
        return false;
    }
    mFetch.load(lo);
    flags = mFetch.allActive() ? kProbeOk : kOutsideBand;
    alignas(32) Weights w;
    const int maxOrder = static_cast<int>(need);
    weights(t, maxOrder, w);
    contract(mFetch.cube(), w, maxOrder, d);
    return true;
}

template <int S>
Sample ProbeT<S>::atIndex(const Eigen::Vector3d& xIndex, Need need) {
    Sample out;
    double d[kDerivCount];
    if (!indexDerivatives(xIndex, need, d, out.flags)) return out;
    out.value = d[kF];
    if (need == Need::Value) return out;
    double g[3], h[6];
    out.flags |= toWorld(d, need, g, h, 1);
    out.gradient = Eigen::Vector3d(g[0], g[1], g[2]);
    if (need == Need::Hessian) {
        out.hessian << h[0], h[1], h[2], h[1], h[3], h[4], h[2], h[4], h[5];
    }
    return out;
}

template <int S>
Sample ProbeT<S>::atWorld(const Eigen::Vector3d& xWorld, Need need) {
    return atIndex(mJ * xWorld + mIndexOffset, need);
}

template <int S>
void ProbeT<S>::atWorld4(const Eigen::Vector3d* const* xWorld, int count, Need need,
                         SampleBlock& out) {
    // In phases over the points (positions, weights and fetches; contractions; the chain
    // rule), each fetch into a cube slot of its own, so that the core overlaps the points'
    // independent loads and dependency chains instead of finishing one point before the next.
    constexpr int kLanes = SampleBlock::kLanes;
    static_assert(kLanes <= probe_detail::FootprintCache<S>::kSlots,
                  "a block's fetches need a cube slot each");
    count = std::clamp(count, 0, kLanes);  // (locate4 reads point 0 for the unused lanes)
    out.count = count;
    if (count == 0) return;
    const int maxOrder = static_cast<int>(need);
    alignas(32) double w[kLanes][3][3][kRow];
    int slot[kLanes];
    bool placed[kLanes];
    alignas(32) double t4[3][kLanes];
    alignas(16) int lo4[3][kLanes];
    constexpr int kLead = S / 2 - 1;  // lo = floor(x) - kLead, as locate()
    unsigned placedBits;
#if CURVFLOW_X86
    if (mAvx2) {
        placedBits = locate4Avx2(mJ, mIndexOffset, xWorld, count, kLead, t4, lo4);
    } else
#endif
    {
        placedBits = locate4Plain(mJ, mIndexOffset, xWorld, count, kLead, t4, lo4);
    }
    for (int l = 0; l < count; ++l) {
        placed[l] = (placedBits >> l) & 1u;
        if (!placed[l]) {
            out.flags[l] = kOutsideBand;
            continue;
        }
        const double t[3] = {t4[0][l], t4[1][l], t4[2][l]};
        mFetch.loadAside(openvdb::Coord(lo4[0][l], lo4[1][l], lo4[2][l]));
        slot[l] = mFetch.slot();
        out.flags[l] = mFetch.allActive() ? kProbeOk : kOutsideBand;
        weights(t, maxOrder, w[l]);
    }
    double d[kLanes][kDerivCount];
    for (int l = 0; l < count; ++l) {
        if (placed[l]) contract(mFetch.cube(slot[l]), w[l], maxOrder, d[l]);
    }
    for (int l = 0; l < count; ++l) {
        // lanes left unset read as a default Sample (zeros)
        out.value[l] = placed[l] ? d[l][kF] : 0.0;
        if (placed[l] && need != Need::Value) {
            out.flags[l] |= toWorld(d[l], need, &out.gradient[0][l], &out.hessian[0][l], kLanes);
        } else {
            for (auto& c : out.gradient) c[l] = 0.0;
        }
        if (!placed[l] || need != Need::Hessian) {
            for (auto& c : out.hessian) c[l] = 0.0;
        }
    }
}

template <int S>
bool ProbeT<S>::cellValueBounds(const Eigen::Vector3d& xIndex, double& lo, double& hi,
                                std::uint32_t& flags) {
    if (valueAbsWeightSum() <= 0.0 ||
        !(std::abs(xIndex[0]) < kFar && std::abs(xIndex[1]) < kFar && std::abs(xIndex[2]) < kFar)) {
        return false;
    }
    const openvdb::Coord c(static_cast<int>(std::floor(xIndex[0])) - S / 2 + 1,
                           static_cast<int>(std::floor(xIndex[1])) - S / 2 + 1,
                           static_cast<int>(std::floor(xIndex[2])) - S / 2 + 1);
    mFetch.load(c);
    flags = mFetch.allActive() ? kProbeOk : kOutsideBand;
    double m, M;
    if (!mFetch.range(m, M)) return false;  // a NaN in the footprint
    const double mid = 0.5 * (m + M);
    const double half = 0.5 * (M - m) * mValueL1;
    lo = mid - half;
    hi = mid + half;
    return true;
}

Sample SampleBlock::sample(int l) const {
    Sample s;
    s.value = value[l];
    s.gradient = Eigen::Vector3d(gradient[0][l], gradient[1][l], gradient[2][l]);
    const double* h = &hessian[0][l];
    constexpr int k = kLanes;
    s.hessian << h[0], h[k], h[2 * k], h[k], h[3 * k], h[4 * k], h[2 * k], h[4 * k], h[5 * k];
    s.flags = flags[l];
    return s;
}

void SampleBlock::set(int l, const Sample& s) {
    value[l] = s.value;
    for (int i = 0; i < 3; ++i) gradient[i][l] = s.gradient[i];
    constexpr int kSym[6][2] = {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}, {2, 2}};
    for (int k = 0; k < 6; ++k) hessian[k][l] = s.hessian(kSym[k][0], kSym[k][1]);
    flags[l] = s.flags;
}

template class ProbeT<2>;
template class ProbeT<4>;
template class ProbeT<6>;
template class ProbeT<8>;

namespace {
using ProbeVariant = std::variant<ProbeT<2>, ProbeT<4>, ProbeT<6>, ProbeT<8>>;
ProbeVariant makeProbe(const openvdb::FloatGrid& grid, const FilterSet& filters) {
    const int s = filters.support();
    if (s <= 2) return ProbeVariant(std::in_place_type<ProbeT<2>>, grid, filters);
    if (s <= 4) return ProbeVariant(std::in_place_type<ProbeT<4>>, grid, filters);
    if (s <= 6) return ProbeVariant(std::in_place_type<ProbeT<6>>, grid, filters);
    if (s <= 8) return ProbeVariant(std::in_place_type<ProbeT<8>>, grid, filters);
    throw ConfigError(detail::concat("filter set '", filters.spec(), "' has support ", s,
                                     "; the probe supports at most 8"));
}
}  // namespace

Probe::Probe(const openvdb::FloatGrid& grid, const FilterSet& filters)
    : mProbe(makeProbe(grid, filters)) {}

int Probe::support() const {
    return std::visit([](const auto& p) { return p.support(); }, mProbe);
}

}  // namespace curvflow::curvature
