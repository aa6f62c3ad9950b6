// SPDX-License-Identifier: Apache-2.0
#include "levelset/surface_measures.h"

#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include "curvature/util/math.h"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#elif defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace curvflow::levelset {

namespace {
/// phi on one leaf and a layer of voxels around it, in a 10^3 block: the leaf's buffer and
/// what the 19-point stencil of its voxels reads from its 6 face and 12 edge neighbours (a
/// neighbour that is a tile gives its value, as the tree would). The 8 corner regions are
/// never read. One fill per leaf, then every voxel's stencil is 19 branch-free reads.
class PaddedLeaf {
public:
    using Leaf = openvdb::FloatTree::LeafNodeType;
    static constexpr int kDim = int(Leaf::DIM);
    static constexpr int kSide = kDim + 2;

    template <class AccT>
    void fill(AccT& acc, const Leaf& leaf) {
        const float* src = leaf.buffer().data();
        for (int x = 0; x < kDim; ++x) {
            for (int y = 0; y < kDim; ++y) {
                std::memcpy(mData + index(x, y, 0), src + ((x << 6) | (y << 3)), sizeof(float) * kDim);
            }
        }
        const openvdb::Coord origin = leaf.origin();
        // the 6 face and 12 edge neighbours, each with its offsets known at compile time (a
        // loop over the 27 offsets spent more on its index arithmetic than on the copies)
        copyNeighbour<-1, 0, 0>(acc, origin);
        copyNeighbour<1, 0, 0>(acc, origin);
        copyNeighbour<0, -1, 0>(acc, origin);
        copyNeighbour<0, 1, 0>(acc, origin);
        copyNeighbour<0, 0, -1>(acc, origin);
        copyNeighbour<0, 0, 1>(acc, origin);
        copyNeighbour<-1, -1, 0>(acc, origin);
        copyNeighbour<-1, 1, 0>(acc, origin);
        copyNeighbour<1, -1, 0>(acc, origin);
        copyNeighbour<1, 1, 0>(acc, origin);
        copyNeighbour<-1, 0, -1>(acc, origin);
        copyNeighbour<-1, 0, 1>(acc, origin);
        copyNeighbour<1, 0, -1>(acc, origin);
        copyNeighbour<1, 0, 1>(acc, origin);
        copyNeighbour<0, -1, -1>(acc, origin);
        copyNeighbour<0, -1, 1>(acc, origin);
        copyNeighbour<0, 1, -1>(acc, origin);
        copyNeighbour<0, 1, 1>(acc, origin);
    }
    /// Where the value at leaf-local x, y, z lives; x, y and z step by kStrideX, kStrideY, 1.
    const float* at(int x, int y, int z) const { return mData + index(x, y, z); }
    static constexpr int kStrideX = kSide * kSide, kStrideY = kSide;

private:
    /// The padded cells of the neighbour leaf at offset (OX, OY, OZ) (each -1, 0 or 1, at most
    /// two nonzero): its face or edge layer next to this leaf, or its tile value where it is
    /// no leaf.
    template <int OX, int OY, int OZ, class AccT>
    void copyNeighbour(AccT& acc, const openvdb::Coord& origin) {
        const openvdb::Coord c = origin.offsetBy(kDim * OX, kDim * OY, kDim * OZ);
        const Leaf* other = acc.probeConstLeaf(c);
        // padded coordinates [lo, hi) per axis; the neighbour's own are these & 7
        constexpr int xlo = OX < 0 ? -1 : OX > 0 ? kDim : 0, xhi = OX == 0 ? kDim : xlo + 1;
        constexpr int ylo = OY < 0 ? -1 : OY > 0 ? kDim : 0, yhi = OY == 0 ? kDim : ylo + 1;
        constexpr int zlo = OZ < 0 ? -1 : OZ > 0 ? kDim : 0;
        if (other) {
            const float* data = other->buffer().data();
            for (int x = xlo; x < xhi; ++x) {
                for (int y = ylo; y < yhi; ++y) {
                    const float* run = data + (((x & 7) << 6) | ((y & 7) << 3));
                    if constexpr (OZ == 0) {  // a whole run along z, contiguous on both sides
                        std::memcpy(mData + index(x, y, 0), run, sizeof(float) * kDim);
                    } else {
                        mData[index(x, y, zlo)] = run[zlo & 7];
                    }
                }
            }
            return;
        }
        const float tile = acc.getValue(c);
        for (int x = xlo; x < xhi; ++x) {
            for (int y = ylo; y < yhi; ++y) {
                if constexpr (OZ == 0) {
                    std::fill(mData + index(x, y, 0), mData + index(x, y, 0) + kDim, tile);
                } else {
                    mData[index(x, y, zlo)] = tile;
                }
            }
        }
    }

    static_assert(Leaf::LOG2DIM == 3, "the index arithmetic assumes 8^3 leaves");
    static constexpr int index(int x, int y, int z) {
        return (x + 1) * kSide * kSide + (y + 1) * kSide + (z + 1);
    }
    // the reads of a half row's stencil stay within [1, 999] (the 4-wide loads included)
    float mData[kSide * kSide * kSide] = {};
};

#pragma GCC diagnostic ignored "-Wpsabi"  // V4 never crosses a non-inlined call
/// Four doubles, lane by lane (GCC/Clang vector extension).
typedef double V4 __attribute__((vector_size(32)));

/// The curvature terms of four voxels: |g|^2 and |g| (index units), kappa (world units) and
/// kappa^2 - 2 K (before the clamp at 0). Every lane computes exactly the scalar formulas
/// in the scalar order: kappa = (|g|^2 tr H - g.H.g) / |g|^3, K = g.adj(H).g / |g|^4
/// (DESIGN.md). This file is compiled with -ffp-contract=off.
struct Terms4 {
    V4 g2, len, kappa, t, w;
};

/// 1 / (2n)!, n = 11 .. 1, alternating in sign: cos(v) = 1 + sum_n kCos[11 - n] v^(2n) + ...
constexpr double kCos[11] = {-1.0 / 1124000727777607680000.0, 1.0 / 2432902008176640000.0,
                             -1.0 / 6402373705728000.0,      1.0 / 20922789888000.0,
                             -1.0 / 87178291200.0,           1.0 / 479001600.0,
                             -1.0 / 3628800.0,               1.0 / 40320.0,
                             -1.0 / 720.0,                   1.0 / 24.0,
                             -0.5};

/// cos(v) for |v| <= pi/2 by its Taylor series to v^22 (the first term left out is below
/// 1.2e-17): the smeared delta's weight without a libm call per voxel (std::cos was ~19 % of
/// measureSurface). The polynomial in u = v^2 by Estrin's scheme, pairs of terms combined
/// with u^2, u^4, u^8: its longest chain of dependent operations is 8 instead of Horner's 23
/// (measureSurface 5.6 % faster). addTermsAvx2 computes the same operations in this order.
__attribute__((always_inline)) inline V4 cosHalfRange(const V4& v) {
    const V4 u = v * v, u2 = u * u, u4 = u2 * u2, u8 = u4 * u4;
    const V4 p0 = 1.0 + kCos[10] * u, p1 = kCos[9] + kCos[8] * u, p2 = kCos[7] + kCos[6] * u,
             p3 = kCos[5] + kCos[4] * u, p4 = kCos[3] + kCos[2] * u, p5 = kCos[1] + kCos[0] * u;
    const V4 q0 = p0 + p1 * u2, q1 = p2 + p3 * u2, q2 = p4 + p5 * u2;
    return (q0 + q1 * u4) + q2 * u8;
}

typedef float F4 __attribute__((vector_size(16)));

/// Four consecutive floats as doubles.
__attribute__((always_inline)) inline V4 load4(const float* p) {
    F4 f;
    std::memcpy(&f, p, sizeof f);
    return __builtin_convertvector(f, V4);
}

/// The curvature terms of the four voxels (x, y, z0 .. z0 + 3) whose value is at `c` in a
/// PaddedLeaf: gradient and Hessian by central differences (index units), then the terms.
/// The weight w of each voxel is the smeared delta (1 + cos(pi p / eps)) / (2 eps) dx^3 =
/// cos^2(pi p / (2 eps)) dx^3 / eps, p its value (|p| < eps for the lanes that are used).
__attribute__((always_inline)) inline void curvatureTerms(const float* c, V4 (&d)[3],
                                                          double halfPiOverEps,
                                                          double dx3OverEps, double invDx,
                                                          Terms4& out) {
    constexpr int X = PaddedLeaf::kStrideX, Y = PaddedLeaf::kStrideY;
    const V4 p = load4(c);
    const V4 xm = load4(c - X), xp = load4(c + X);
    const V4 ym = load4(c - Y), yp = load4(c + Y);
    const V4 zm = load4(c - 1), zp = load4(c + 1);
    d[0] = 0.5 * (xp - xm);
    d[1] = 0.5 * (yp - ym);
    d[2] = 0.5 * (zp - zm);
    V4 h[6];
    h[0] = xp - 2.0 * p + xm;  // xx
    h[1] = yp - 2.0 * p + ym;  // yy
    h[2] = zp - 2.0 * p + zm;  // zz
    h[3] = 0.25 * (load4(c + X + Y) - load4(c + X - Y) - load4(c - X + Y) + load4(c - X - Y));  // xy
    h[4] = 0.25 * (load4(c + X + 1) - load4(c + X - 1) - load4(c - X + 1) + load4(c - X - 1));  // xz
    h[5] = 0.25 * (load4(c + Y + 1) - load4(c + Y - 1) - load4(c - Y + 1) + load4(c - Y - 1));  // yz
    const V4 g2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    const V4 hxx = h[0], hyy = h[1], hzz = h[2], hxy = h[3], hxz = h[4], hyz = h[5];
    const V4 gHg = d[0] * (hxx * d[0] + hxy * d[1] + hxz * d[2]) +
                   d[1] * (hxy * d[0] + hyy * d[1] + hyz * d[2]) +
                   d[2] * (hxz * d[0] + hyz * d[1] + hzz * d[2]);
    const V4 adj[6] = {hyy * hzz - hyz * hyz, hxx * hzz - hxz * hxz, hxx * hyy - hxy * hxy,
                       hxz * hyz - hxy * hzz, hxy * hyz - hxz * hyy, hxy * hxz - hxx * hyz};
    const V4 gAg = adj[0] * d[0] * d[0] + adj[1] * d[1] * d[1] + adj[2] * d[2] * d[2] +
                   2.0 * (adj[3] * d[0] * d[1] + adj[4] * d[0] * d[2] + adj[5] * d[1] * d[2]);
    const V4 len = {std::sqrt(g2[0]), std::sqrt(g2[1]), std::sqrt(g2[2]), std::sqrt(g2[3])};
    const V4 kappa = (g2 * (hxx + hyy + hzz) - gHg) / (g2 * len) * invDx;
    const V4 gauss = gAg / (g2 * g2) * invDx * invDx;
    out.g2 = g2;
    out.len = len;
    out.kappa = kappa;
    out.t = kappa * kappa - 2.0 * gauss;
    const V4 half = cosHalfRange(p * halfPiOverEps);
    out.w = half * half * dx3OverEps;
}

/// What the kernel needs besides phi: the smeared delta, the scale, the index-to-world map.
struct Frame {
    double halfPiOverEps, dx3OverEps, invDx;
    bool linear;                          ///< toWorld is the map; else xform->indexToWorld
    openvdb::Mat4d toWorld;
    const openvdb::math::Transform* xform;
};

/// Per-lane partial sums of one leaf: added up lane by lane at the leaf's end.
struct Sums4 {
    V4 area = {0, 0, 0, 0}, xdotn = {0, 0, 0, 0}, energy = {0, 0, 0, 0}, kappa = {0, 0, 0, 0};
    bool finite = true;
};

typedef long long L4 __attribute__((vector_size(32)));

/// The terms of the four voxels (ijk.x, ijk.y, ijk.z .. ijk.z + 3), whose value is at `c` in a
/// PaddedLeaf, added to `sums` in the lanes set in `lanes` that have |grad phi| > 0 and
/// finite (a lane with an infinite kT^2 clears sums.finite instead). No branch per voxel:
/// the lanes left out add an exact 0.
__attribute__((always_inline)) inline void addTerms(const float* c, unsigned lanes,
                                                    const openvdb::Coord& ijk, const Frame& f,
                                                    Sums4& sums) {
    V4 d[3];
    Terms4 t;
    curvatureTerms(c, d, f.halfPiOverEps, f.dx3OverEps, f.invDx, t);
    const L4 bit = {1, 2, 4, 8};
    const V4 zero = {0, 0, 0, 0};
    const V4 gn = t.len * f.invDx;  // |grad phi|, world units
    // x - x is 0 exactly when x is finite
    const L4 use = ((L4{lanes, lanes, lanes, lanes} & bit) != 0) & (t.g2 > 0.0) & ((gn - gn) == 0.0);
    const V4 kT2 = t.t > 0.0 ? t.t : zero;  // std::max(0.0, t): NaN gives 0
    const L4 finite = (kT2 - kT2) == 0.0;
    if ((use & ~finite)[0] | (use & ~finite)[1] | (use & ~finite)[2] | (use & ~finite)[3]) {
        sums.finite = false;
    }
    const L4 keep = use & finite;
    V4 xw[3];
    if (f.linear) {  // the row-vector convention of Mat4d::transform
        const V4 z = {double(ijk.z()), double(ijk.z() + 1), double(ijk.z() + 2), double(ijk.z() + 3)};
        const double x = ijk.x(), y = ijk.y();
        for (int a = 0; a < 3; ++a) {
            xw[a] = (x * f.toWorld(0, a) + y * f.toWorld(1, a)) + z * f.toWorld(2, a) + f.toWorld(3, a);
        }
    } else {
        for (int l = 0; l < 4; ++l) {
            const openvdb::Vec3d w = f.xform->indexToWorld(ijk.offsetBy(0, 0, l).asVec3d());
            for (int a = 0; a < 3; ++a) xw[a][l] = w[a];
        }
    }
    const V4 xdotn = xw[0] * (d[0] * f.invDx) + xw[1] * (d[1] * f.invDx) + xw[2] * (d[2] * f.invDx);
    const V4 wgn = t.w * gn;  // dA = delta |grad phi| dV
    sums.area += keep ? wgn : zero;
    sums.xdotn += keep ? t.w * xdotn : zero;
    sums.energy += keep ? wgn * kT2 : zero;
    sums.kappa += keep ? wgn * t.kappa : zero;
}

using TermsFn = void (*)(const float*, unsigned, const openvdb::Coord&, const Frame&, Sums4&);
void addTermsPlain(const float* c, unsigned lanes, const openvdb::Coord& ijk, const Frame& f,
                   Sums4& sums) {
    addTerms(c, lanes, ijk, f, sums);
}
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define CF_AVX2 __attribute__((target("avx2"), always_inline)) inline
CF_AVX2 __m256d ld(const float* q) { return _mm256_cvtps_pd(_mm_loadu_ps(q)); }  // exact
CF_AVX2 __m256d set(double v) { return _mm256_set1_pd(v); }
CF_AVX2 __m256d add(__m256d a, __m256d b) { return _mm256_add_pd(a, b); }
CF_AVX2 __m256d sub(__m256d a, __m256d b) { return _mm256_sub_pd(a, b); }
CF_AVX2 __m256d mul(__m256d a, __m256d b) { return _mm256_mul_pd(a, b); }
/// 0.25 ((a - b) - c + d) over the four diagonal neighbours of c along strides s and t.
CF_AVX2 __m256d cross(const float* c, int s, int t, __m256d quarter) {
    return mul(quarter, add(sub(sub(ld(c + s + t), ld(c + s - t)), ld(c - s + t)), ld(c - s - t)));
}
/// to += term in the lanes of keep (+0 elsewhere, which leaves a sum's bits alone).
CF_AVX2 void accumulate(V4& to, __m256d term, __m256d keep) {
    __m256d a;
    std::memcpy(&a, &to, sizeof a);
    a = add(a, _mm256_and_pd(term, keep));
    std::memcpy(&to, &a, sizeof a);
}
#undef CF_AVX2

/// addTerms in AVX2 intrinsics: every lane the same double operations in the same order (no
/// FMA), so the same bits as addTermsPlain (tested). Written out because GCC lowers the
/// generic vectors' float-to-double loads to two half conversions and an insert each, and the
/// square roots to four scalar ones: about 400 instructions per call, against ~250 here.
__attribute__((target("avx2"))) void addTermsAvx2(const float* c, unsigned lanes,
                                                  const openvdb::Coord& ijk, const Frame& f,
                                                  Sums4& sums) {
    if (!f.linear) {  // a frustum map: the transform per voxel, the generic code
        addTerms(c, lanes, ijk, f, sums);
        return;
    }
    constexpr int X = PaddedLeaf::kStrideX, Y = PaddedLeaf::kStrideY;
    const __m256d half = set(0.5), two = set(2.0), quarter = set(0.25), zero = _mm256_setzero_pd();
    const __m256d p = ld(c);
    const __m256d xm = ld(c - X), xp = ld(c + X), ym = ld(c - Y), yp = ld(c + Y);
    const __m256d zm = ld(c - 1), zp = ld(c + 1);
    const __m256d d0 = mul(half, sub(xp, xm)), d1 = mul(half, sub(yp, ym)),
                  d2 = mul(half, sub(zp, zm));
    const __m256d p2 = mul(two, p);
    const __m256d hxx = add(sub(xp, p2), xm), hyy = add(sub(yp, p2), ym), hzz = add(sub(zp, p2), zm);
    const __m256d hxy = cross(c, X, Y, quarter), hxz = cross(c, X, 1, quarter),
                  hyz = cross(c, Y, 1, quarter);
    const __m256d g2 = add(add(mul(d0, d0), mul(d1, d1)), mul(d2, d2));
    const __m256d gHg =
        add(add(mul(d0, add(add(mul(hxx, d0), mul(hxy, d1)), mul(hxz, d2))),
                mul(d1, add(add(mul(hxy, d0), mul(hyy, d1)), mul(hyz, d2)))),
            mul(d2, add(add(mul(hxz, d0), mul(hyz, d1)), mul(hzz, d2))));
    const __m256d a0 = sub(mul(hyy, hzz), mul(hyz, hyz)), a1 = sub(mul(hxx, hzz), mul(hxz, hxz)),
                  a2 = sub(mul(hxx, hyy), mul(hxy, hxy)), a3 = sub(mul(hxz, hyz), mul(hxy, hzz)),
                  a4 = sub(mul(hxy, hyz), mul(hxz, hyy)), a5 = sub(mul(hxy, hxz), mul(hxx, hyz));
    const __m256d gAg =
        add(add(add(mul(mul(a0, d0), d0), mul(mul(a1, d1), d1)), mul(mul(a2, d2), d2)),
            mul(two, add(add(mul(mul(a3, d0), d1), mul(mul(a4, d0), d2)), mul(mul(a5, d1), d2))));
    const __m256d len = _mm256_sqrt_pd(g2), invDx = set(f.invDx);
    const __m256d kappa =
        mul(_mm256_div_pd(sub(mul(g2, add(add(hxx, hyy), hzz)), gHg), mul(g2, len)), invDx);
    const __m256d gauss = mul(mul(_mm256_div_pd(gAg, mul(g2, g2)), invDx), invDx);
    const __m256d t = sub(mul(kappa, kappa), mul(two, gauss));
    // the smeared delta's weight: cosHalfRange, then its square
    const __m256d v = mul(p, set(f.halfPiOverEps)), u = mul(v, v);
    const __m256d u2 = mul(u, u), u4 = mul(u2, u2), u8 = mul(u4, u4);
    const __m256d e0 = add(set(1.0), mul(set(kCos[10]), u)),
                  e1 = add(set(kCos[9]), mul(set(kCos[8]), u)),
                  e2 = add(set(kCos[7]), mul(set(kCos[6]), u)),
                  e3 = add(set(kCos[5]), mul(set(kCos[4]), u)),
                  e4 = add(set(kCos[3]), mul(set(kCos[2]), u)),
                  e5 = add(set(kCos[1]), mul(set(kCos[0]), u));
    const __m256d q0 = add(e0, mul(e1, u2)), q1 = add(e2, mul(e3, u2)), q2 = add(e4, mul(e5, u2));
    const __m256d cw = add(add(q0, mul(q1, u4)), mul(q2, u8));
    const __m256d w = mul(mul(cw, cw), set(f.dx3OverEps));

    const __m256d gn = mul(len, invDx);  // |grad phi|, world units
    const __m256i bit = _mm256_setr_epi64x(1, 2, 4, 8);
    const __m256d inLanes = _mm256_castsi256_pd(
        _mm256_cmpeq_epi64(_mm256_and_si256(_mm256_set1_epi64x(lanes), bit), bit));
    // x - x is 0 exactly when x is finite
    const __m256d use = _mm256_and_pd(_mm256_and_pd(inLanes, _mm256_cmp_pd(g2, zero, _CMP_GT_OQ)),
                                      _mm256_cmp_pd(sub(gn, gn), zero, _CMP_EQ_OQ));
    const __m256d kT2 = _mm256_and_pd(t, _mm256_cmp_pd(t, zero, _CMP_GT_OQ));  // NaN gives 0
    const __m256d finite = _mm256_cmp_pd(sub(kT2, kT2), zero, _CMP_EQ_OQ);
    if (_mm256_movemask_pd(_mm256_andnot_pd(finite, use))) sums.finite = false;
    const __m256d keep = _mm256_and_pd(use, finite);
    const __m256d z = _mm256_setr_pd(double(ijk.z()), double(ijk.z() + 1), double(ijk.z() + 2),
                                     double(ijk.z() + 3));
    const double x = ijk.x(), y = ijk.y();
    __m256d xw[3];
    for (int a = 0; a < 3; ++a) {  // the row-vector convention of Mat4d::transform
        xw[a] = add(add(set(x * f.toWorld(0, a) + y * f.toWorld(1, a)), mul(z, set(f.toWorld(2, a)))),
                    set(f.toWorld(3, a)));
    }
    const __m256d xdotn =
        add(add(mul(xw[0], mul(d0, invDx)), mul(xw[1], mul(d1, invDx))), mul(xw[2], mul(d2, invDx)));
    const __m256d wgn = mul(w, gn);  // dA = delta |grad phi| dV
    accumulate(sums.area, wgn, keep);
    accumulate(sums.xdotn, mul(w, xdotn), keep);
    accumulate(sums.energy, mul(wgn, kT2), keep);
    accumulate(sums.kappa, mul(wgn, kappa), keep);
}
TermsFn termsFunction() {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") ? addTermsAvx2 : addTermsPlain;
}
#else
TermsFn termsFunction() { return addTermsPlain; }
#endif

/// Bit z of `finite`, `inside`, `near`: whether |p| of the row's voxel z (p = row[z]) is
/// finite, below `dxBound`, below `epsBound` (false for NaN: ordered comparisons).
inline void rowBits(const float* row, float dxBound, float epsBound, unsigned& finite,
                    unsigned& inside, unsigned& near) {
#if defined(__SSE2__)
    // Two four-float halves: clear the sign bits, compare, one bit per lane (movemask).
    const __m128 absMask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
    const __m128 lo = _mm_and_ps(_mm_loadu_ps(row), absMask);
    const __m128 hi = _mm_and_ps(_mm_loadu_ps(row + 4), absMask);
    const __m128 maxv = _mm_set1_ps(std::numeric_limits<float>::max());
    const __m128 dxv = _mm_set1_ps(dxBound), epsv = _mm_set1_ps(epsBound);
    auto bits = [](__m128 a, __m128 b) {
        return unsigned(_mm_movemask_ps(a)) | (unsigned(_mm_movemask_ps(b)) << 4);
    };
    finite = bits(_mm_cmple_ps(lo, maxv), _mm_cmple_ps(hi, maxv));
    inside = bits(_mm_cmplt_ps(lo, dxv), _mm_cmplt_ps(hi, dxv));
    near = bits(_mm_cmplt_ps(lo, epsv), _mm_cmplt_ps(hi, epsv));
#else
    finite = inside = near = 0;
    for (unsigned z = 0; z < 8; ++z) {
        const float p = std::abs(row[z]);
        finite |= unsigned(p <= std::numeric_limits<float>::max()) << z;
        inside |= unsigned(p < dxBound) << z;
        near |= unsigned(p < epsBound) << z;
    }
#endif
}

struct LeafSums {
    double area = 0, xdotn = 0, energy = 0, kappa = 0;
    std::size_t band = 0, interface = 0;
    bool finite = true;
};
}  // namespace

SurfaceMeasures measureSurface(const openvdb::FloatGrid& phi, bool threaded, bool vectorized) {
    using LeafManager = openvdb::tree::LeafManager<const openvdb::FloatTree>;
    LeafManager leafs(phi.tree());
    std::vector<LeafSums> sums(leafs.leafCount());
    const double dx = phi.voxelSize()[0], dx3 = dx * dx * dx;
    const double eps = 1.5 * dx;  // smeared-delta half-width
    const double kPi = 3.14159265358979323846;
    const double halfPiOverEps = 0.5 * kPi / eps, dx3OverEps = dx3 / eps;
    const openvdb::math::Transform& xform = phi.transform();

    // Index-to-world without a virtual call per voxel when the map is affine (it always is
    // for the level sets built here; a frustum map falls back to the transform).
    Frame frame;
    frame.halfPiOverEps = halfPiOverEps;
    frame.dx3OverEps = dx3OverEps;
    frame.invDx = 1.0 / dx;
    frame.linear = xform.isLinear();
    frame.toWorld =
        frame.linear ? xform.baseMap()->getAffineMap()->getConstMat4() : openvdb::Mat4d::identity();
    frame.xform = &xform;
    static const TermsFn fastest = termsFunction();
    const TermsFn terms = vectorized ? fastest : addTermsPlain;
    // For a float p, p < x (in double) exactly when p < the least float >= x.
    auto floatBound = [](double x) {
        float f = static_cast<float>(x);
        if (double(f) < x) f = std::nextafter(f, std::numeric_limits<float>::infinity());
        return f;
    };
    const float dxBound = floatBound(dx), epsBound = floatBound(eps);
    // Per leaf, row by row (x, y): count the active voxels, mark those within the smeared
    // delta's support, and take each half row that has one (z 0-3, 4-7) four voxels at a
    // time, into per-lane sums.
    auto body = [&](const tbb::blocked_range<std::size_t>& r) {
        openvdb::tree::ValueAccessor<const openvdb::FloatTree> acc(phi.tree());
        PaddedLeaf v;
        for (std::size_t n = r.begin(); n != r.end(); ++n) {
            LeafSums s;
            Sums4 lanes;
            const auto& leaf = leafs.leaf(n);
            const float* data = leaf.buffer().data();
            bool filled = false;
            const auto& mask = leaf.getValueMask();
            for (int row = 0; row < 64; ++row) {
                // the mask's words as bytes: byte (8 x + y) holds the z-bits of row (x, y)
                const unsigned active =
                    unsigned(mask.template getWord<std::uint64_t>(row >> 3) >> (8 * (row & 7))) & 0xffu;
                if (active == 0) continue;
                unsigned finite, inside, near;  // per z: finite, |p| < dx, |p| < eps
                rowBits(data + 8 * row, dxBound, epsBound, finite, inside, near);
                s.band += std::size_t(popcount64(active));
                s.interface += std::size_t(popcount64(inside & active));
                if ((finite & active) != active) s.finite = false;
                near &= active;
                if (near == 0) continue;
                if (!filled) {
                    v.fill(acc, leaf);
                    filled = true;
                }
                const int x = row >> 3, y = row & 7;
                for (int z0 = 0; z0 < 8; z0 += 4) {
                    const unsigned bits = (near >> z0) & 0xfu;
                    if (bits == 0) continue;
                    terms(v.at(x, y, z0), bits, leaf.origin().offsetBy(x, y, z0), frame, lanes);
                }
            }
            for (int l = 0; l < 4; ++l) {  // lane order: thread-count independent
                s.area += lanes.area[l];
                s.xdotn += lanes.xdotn[l];
                s.energy += lanes.energy[l];
                s.kappa += lanes.kappa[l];
            }
            s.finite = s.finite && lanes.finite;
            sums[n] = s;
        }
    };
    const tbb::blocked_range<std::size_t> range(0, leafs.leafCount(), 8);
    if (threaded) tbb::parallel_for(range, body); else body(range);

    SurfaceMeasures m;
    double kappaSum = 0.0, xdotn = 0.0;
    for (const LeafSums& s : sums) {  // leaf order: thread-count independent
        m.area += s.area;
        xdotn += s.xdotn;
        m.energy += s.energy;
        kappaSum += s.kappa;
        m.bandVoxels += s.band;
        m.interfaceVoxels += s.interface;
        m.finite = m.finite && s.finite;
    }
    m.volume = xdotn / 3.0;  // divergence theorem: V = (1/3) integral of x.n dA
    m.meanKappa = m.area > 0.0 ? kappaSum / m.area : 0.0;
    return m;
}

}  // namespace curvflow::levelset
