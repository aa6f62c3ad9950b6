// SPDX-License-Identifier: Apache-2.0
/// The vector kernels of the normal-map flow (normal_diffusion_kernels.h), each written once
/// over lanes and instantiated plainly and for AVX2.
///
/// Exactness: this source is listed in curvflow_exact_fp() (CMakeLists.txt), so it is
/// compiled with -ffp-contract=off (no multiply-add is fused, in either instantiation) and
/// -fno-math-errno (the lane-by-lane square roots become vector instructions). The kernels
/// compute, lane by lane, the operations of the formulas in normal_diffusion_flow.cc in the
/// order written there, so the two instantiations, and any split of the rows into blocks,
/// give the same bits.
///
/// Lanes that are not inner voxels compute something (branches per lane would cost more)
/// and are then masked: every output there is +0. A neighbour that is not an inner voxel is
/// read as some finite value and either masked or weighed by +0 (adding +-0 to a sum that is
/// not -0 leaves its bits as they are).
#include "levelset/normal_diffusion_kernels.h"

#include <cmath>
#include <cstdint>
#include <limits>

#include "curvature/util/lanes.h"
#include "curvature/util/math.h"

namespace curvflow::levelset::detail {

namespace {
using simd::D4;
using simd::F4;
using simd::F8;
using simd::I8;
using simd::L4;

// ---- rows and their neighbours ----

/// The rows holding the six face neighbours of row r (-x, +x, -y, +y, -z, +z).
struct Faces {
    std::size_t q[6];
};
CURVFLOW_INLINE Faces facesOf(const InnerRows& rows, std::size_t r) {
    Faces f;
    for (int k = 0; k < 6; ++k) f.q[k] = std::size_t(rows.nb[std::size_t(k)][r]);
    return f;
}
/// Per face, bit z set where lane z's neighbour is an inner voxel (along z the lane below or
/// above, across the row's ends the last lane of the row below, the first of the row above).
CURVFLOW_INLINE void faceBits(const InnerRows& rows, std::size_t r, const Faces& f,
                              unsigned (&bits)[6]) {
    const unsigned own = rows.lanes[r];
    for (int k = 0; k < 4; ++k) bits[k] = rows.lanes[f.q[k]];
    bits[4] = ((own << 1) | (unsigned(rows.lanes[f.q[4]]) >> 7)) & 0xffu;
    bits[5] = (own >> 1) | ((unsigned(rows.lanes[f.q[5]]) & 1u) << 7);
}
/// The values of `field` across face k of the eight voxels c (of one row) of that field,
/// whether or not the neighbour is an inner voxel.
CURVFLOW_INLINE F8 across(const float* field, F8 c, const Faces& f, int k) {
    if (k < 4) return simd::loadF8(field + 8 * f.q[k]);
    if (k == 4) return simd::shiftInFirst(c, field[8 * f.q[4] + 7]);
    return simd::shiftInLast(c, field[8 * f.q[5]]);
}
/// The same, but the voxel itself where the neighbour is not an inner voxel.
template <class Isa>
CURVFLOW_INLINE F8 neighbour(const float* field, F8 c, const Faces& f, const unsigned (&bits)[6],
                             int k) {
    return simd::blend<Isa>(simd::laneMask8(bits[k]), across(field, c, f, k), c);
}
/// The difference of `field` along axis a at the voxels c: (f+ - f-) / 2, one-sided f+ - f-
/// where one neighbour is missing (it reads as the voxel itself), 0 where both are.
template <class Isa>
CURVFLOW_INLINE F8 axisDiff(const float* field, F8 c, const Faces& f, const unsigned (&bits)[6],
                            int a) {
    const F8 d = neighbour<Isa>(field, c, f, bits, 2 * a + 1) - neighbour<Isa>(field, c, f, bits, 2 * a);
    return simd::blend<Isa>(simd::laneMask8(bits[2 * a] & bits[2 * a + 1]), d * 0.5f, d);
}

// ---- the gradient of phi on the flat band ----

/// grad phi (index units) at FlatBand voxel i in doubles: central differences, one-sided
/// where a neighbour is missing (then its index is i itself: the weight is 1 instead of 1/2,
/// chosen by a select, not a branch; x 1.0 is exact).
CURVFLOW_INLINE void gradientAt(const FlatBand& band, std::int32_t i, double (&g)[3]) {
    const Neighbours& v = band.nb[std::size_t(i)];
    for (int a = 0; a < 3; ++a) {
        const std::int32_t m = v[std::size_t(2 * a)], p = v[std::size_t(2 * a + 1)];
        const double d = double(band.phi[std::size_t(p)]) - double(band.phi[std::size_t(m)]);
        g[a] = (((m != i) & (p != i)) ? 0.5 : 1.0) * d;
    }
}

// ---- the kernels ----

template <class Isa>
CURVFLOW_INLINE void normalsKernel(const FlatBand& band, const InnerRows& rows, double invDx,
                                   const NormalsOut& out, std::size_t b, std::size_t e) {
    float* n[3] = {out.n->x.data(), out.n->y.data(), out.n->z.data()};
    float* grad[3] = {nullptr, nullptr, nullptr};
    if (out.grad) {
        for (int a = 0; a < 3; ++a) grad[a] = (*out.grad)[a];
    }
    const F4 zero = {0.f, 0.f, 0.f, 0.f};
    for (std::size_t r = b; r < e; ++r) {
        for (unsigned h = 0; h < 8; h += 4) {  // two halves of four lanes: doubles
            const std::size_t o = 8 * r + h;
            const unsigned bits = (unsigned(rows.lanes[r]) >> h) & 0xfu;
            if (bits == 0) {
                for (int a = 0; a < 3; ++a) simd::store(n[a] + o, zero);
                simd::store(out.normGrad + o, zero);
                simd::store(out.phi + o, zero);
                if (out.grad) {
                    for (int a = 0; a < 3; ++a) simd::store(grad[a] + o, zero);
                }
                continue;
            }
            const std::int32_t* v = rows.voxel.data() + o;
            double gl[4][3];
            for (int l = 0; l < 4; ++l) gradientAt(band, v[l], gl[l]);
            const L4 in = simd::laneMask4(bits);
            D4 g[3];
            for (int a = 0; a < 3; ++a) g[a] = simd::keep(in, D4{gl[0][a], gl[1][a], gl[2][a], gl[3][a]});
            const D4 len = simd::sqrt((g[0] * g[0] + g[1] * g[1]) + g[2] * g[2]);
            const L4 ok = (len > 0.0) & (len < std::numeric_limits<double>::infinity());
            const D4 inv = 1.0 / len;  // one division, three products
            for (int a = 0; a < 3; ++a) simd::store(n[a] + o, simd::toFloat(simd::keep(ok, g[a] * inv)));
            simd::store(out.normGrad + o, simd::toFloat(simd::keep(ok, len * invDx)));
            const F4 p = {band.phi[std::size_t(v[0])], band.phi[std::size_t(v[1])],
                          band.phi[std::size_t(v[2])], band.phi[std::size_t(v[3])]};
            const simd::I4 inF = (simd::I4{1, 2, 4, 8} & std::int32_t(bits)) != 0;
            simd::store(out.phi + o, simd::floatsOf(simd::bitsOf(p) & inF));
            if (out.grad) {
                for (int a = 0; a < 3; ++a) simd::store(grad[a] + o, simd::toFloat(g[a]));
            }
        }
    }
}

template <class Isa>
CURVFLOW_INLINE void weightsKernel(const InnerRows& rows, const float* g, float* w,
                                   std::size_t b, std::size_t e) {
    for (std::size_t r = b; r < e; ++r) {
        const Faces f = facesOf(rows, r);
        unsigned bits[6];
        faceBits(rows, r, f, bits);
        const unsigned own = rows.lanes[r];
        F8 gf[6];  // the face conductances, +0 where either voxel is not an inner voxel
        if (g) {
            const F8 gi = simd::loadF8(g + 8 * r);
            for (int k = 0; k < 6; ++k) {
                gf[k] = simd::keep(simd::laneMask8(bits[k] & own), 0.5f * (gi + across(g, gi, f, k)));
            }
        } else {
            for (int k = 0; k < 6; ++k) gf[k] = simd::keep(simd::laneMask8(bits[k] & own), simd::splatF8(1.f));
        }
        F8 sum = {};
        for (int k = 0; k < 6; ++k) sum = sum + gf[k];
        float* wr = w + 32 * r;
        simd::store(wr, 1.f - kNormalDt * sum);
        for (int a = 0; a < 3; ++a) simd::store(wr + 8 * (1 + a), kNormalDt * gf[2 * a + 1]);
    }
}

template <class Isa>
CURVFLOW_INLINE void diffuseKernel(const InnerRows& rows, const float* w, const NormalField& n,
                                   NormalField& out, std::size_t b, std::size_t e) {
    for (std::size_t r = b; r < e; ++r) {
        const Faces f = facesOf(rows, r);
        // w_c, then the faces -x .. +z: each - face is the + face of the row before
        const float* wr = w + 32 * r;
        F8 wf[7];
        wf[0] = simd::loadF8(wr);
        wf[1] = simd::loadF8(w + 32 * f.q[0] + 8);
        wf[2] = simd::loadF8(wr + 8);
        wf[3] = simd::loadF8(w + 32 * f.q[2] + 16);
        wf[4] = simd::loadF8(wr + 16);
        wf[6] = simd::loadF8(wr + 24);
        wf[5] = simd::shiftInFirst(wf[6], w[32 * f.q[4] + 24 + 7]);
        F8 c[3], m[3];
        for (int k = 0; k < 3; ++k) {
            const float* field = n[k];
            c[k] = simd::loadF8(field + 8 * r);
            F8 sum = F8{} + wf[0] * c[k];
            for (int j = 0; j < 6; ++j) sum = sum + wf[1 + j] * across(field, c[k], f, j);
            m[k] = sum;
        }
        const F8 len2 = (m[0] * m[0] + m[1] * m[1]) + m[2] * m[2];
        const I8 ok = (len2 > 0.f) & simd::laneMask8(rows.lanes[r]);
        const F8 inv = simd::blend<Isa>(ok, 1.f / simd::sqrt(len2), simd::splatF8(1.f));
        for (int k = 0; k < 3; ++k) simd::store(out[k] + 8 * r, simd::blend<Isa>(ok, m[k] * inv, c[k]));
    }
}

/// e^x for x <= 0 in floats, by Cephes' expf: n = round(x log2 e), r = (x - n C1) - n C2
/// (C1 + C2 = ln 2), e^r by its degree-7 polynomial, times 2^n; 0 below -87.33654, where 2^n
/// would leave the normal floats (and for NaN). Within a few ulp of std::exp. n is rounded by
/// adding and subtracting 1.5 * 2^23, which for |x log2 e| <= 126 rounds to the nearest
/// integer, ties to even, as nearbyint does (but gives +0 for -0, which changes no result).
constexpr float kExpLow = -87.33654f, kLog2e = 1.44269504088896341f, kExpC1 = 0.693359375f,
                kExpC2 = -2.12194440e-4f, kRound = 12582912.f;
constexpr float kExpP[6] = {1.9875691500e-4f, 1.3981999507e-3f, 8.3334519073e-3f,
                            4.1665795894e-2f, 1.6666665459e-1f, 5.0000001201e-1f};
template <class Isa>
CURVFLOW_INLINE F8 expNonPositive(F8 x) {
    const I8 in = x >= kExpLow;
    const F8 xc = simd::blend<Isa>(in, x, simd::splatF8(kExpLow));
    const F8 n = (xc * kLog2e + kRound) - kRound;
    const F8 r = (xc - n * kExpC1) - n * kExpC2;
    F8 p = simd::splatF8(kExpP[0]);
    for (int i = 1; i < 6; ++i) p = p * r + kExpP[i];
    const F8 y = (p * (r * r) + r) + 1.f;
    const I8 scale = (__builtin_convertvector(n, I8) + 127) << 23;
    return simd::keep(in, y * simd::floatsOf(scale));
}

template <class Isa>
CURVFLOW_INLINE void conductanceKernel(const InnerRows& rows, const NormalField& n,
                                       float inv2mu2, float* g, std::size_t b, std::size_t e) {
    for (std::size_t r = b; r < e; ++r) {
        const Faces f = facesOf(rows, r);
        unsigned bits[6];
        faceBits(rows, r, f, bits);
        F8 c[3];
        for (int k = 0; k < 3; ++k) c[k] = simd::loadF8(n[k] + 8 * r);
        F8 v2 = {};
        for (int a = 0; a < 3; ++a) {
            for (int k = 0; k < 3; ++k) {
                const F8 d = axisDiff<Isa>(n[k], c[k], f, bits, a);
                v2 = v2 + d * d;
            }
        }
        simd::store(g + 8 * r, simd::keep(simd::laneMask8(rows.lanes[r]), expNonPositive<Isa>(-v2 * inv2mu2)));
    }
}

template <class Isa>
CURVFLOW_INLINE void divergenceKernel(const InnerRows& rows, const NormalField& n, float invDx,
                                      float* div, std::size_t b, std::size_t e) {
    for (std::size_t r = b; r < e; ++r) {
        const Faces f = facesOf(rows, r);
        unsigned bits[6];
        faceBits(rows, r, f, bits);
        F8 d = {};
        for (int a = 0; a < 3; ++a) d = d + axisDiff<Isa>(n[a], simd::loadF8(n[a] + 8 * r), f, bits, a);
        simd::store(div + 8 * r, simd::keep(simd::laneMask8(rows.lanes[r]), d * invDx));
    }
}

/// One face of the compact curvature: d / sqrt(d^2 + t1^2 + t2^2) (0 where that is 0), with d
/// the difference of phi across the face and t1, t2 the means of the other two gradient
/// components at its two voxels, in this order of operations.
CURVFLOW_INLINE float compactFace(float d, float t1, float t2) {
    const float len2 = (d * d + t1 * t1) + t2 * t2;
    return len2 > 0.f ? d / std::sqrt(len2) : 0.f;
}

/// The compact curvature (index units) at FlatBand voxel i, voxel by voxel: for a voxel with
/// a face neighbour outside the inner band, whose face normal is then the voxel's own
/// central normal, or the neighbour's gradient is not in row layout.
CURVFLOW_INLINE float compactCurvatureAt(const FlatBand& band, std::int32_t i) {
    const Neighbours& v = band.nb[std::size_t(i)];
    auto gradientF = [&](std::int32_t j, float (&g)[3]) {
        double gd[3];
        gradientAt(band, j, gd);
        for (int a = 0; a < 3; ++a) g[a] = float(gd[a]);
    };
    float gi[3];
    gradientF(i, gi);
    const float gl = std::sqrt((gi[0] * gi[0] + gi[1] * gi[1]) + gi[2] * gi[2]);
    const float inv = gl > 0.f ? 1.f / gl : 0.f;
    const float pi = band.phi[std::size_t(i)];
    float sum = 0.f;
    for (int a = 0; a < 3; ++a) {
        const int c1 = a == 0 ? 1 : 0, c2 = a == 2 ? 1 : 2;  // the other two axes, ascending
        float face[2];
        for (int s = 0; s < 2; ++s) {
            const std::int32_t j = v[std::size_t(2 * a + s)];
            if (j == i) {  // no voxel across this face: the central normal
                face[s] = gi[a] * inv;
                continue;
            }
            float gj[3];
            gradientF(j, gj);
            const float pj = band.phi[std::size_t(j)];
            face[s] = compactFace(s ? pj - pi : pi - pj, 0.5f * (gi[c1] + gj[c1]),
                                  0.5f * (gi[c2] + gj[c2]));
        }
        sum += face[1] - face[0];
    }
    return sum;
}

template <class Isa>
CURVFLOW_INLINE void compactKernel(const FlatBand& band, const InnerRows& rows, const float* phi,
                                   const NormalField& grad, float limit, float invDx,
                                   float* kappa, std::size_t b, std::size_t e) {
    for (std::size_t r = b; r < e; ++r) {
        const unsigned own = rows.lanes[r];
        const F8 c = simd::loadF8(phi + 8 * r);
        const unsigned near = simd::bitsOfMask(simd::abs(c) < limit) & own;
        if (near == 0) {
            simd::store(kappa + 8 * r, F8{});
            continue;
        }
        const Faces f = facesOf(rows, r);
        unsigned bits[6];
        faceBits(rows, r, f, bits);
        // eight at a time where all six neighbours are inner voxels, the others one by one
        const unsigned fast = near & bits[0] & bits[1] & bits[2] & bits[3] & bits[4] & bits[5];
        F8 gi[3];
        for (int a = 0; a < 3; ++a) gi[a] = simd::loadF8(grad[a] + 8 * r);
        F8 sum = {};
        for (int a = 0; a < 3; ++a) {
            const int c1 = a == 0 ? 1 : 0, c2 = a == 2 ? 1 : 2;
            F8 face[2];
            for (int s = 0; s < 2; ++s) {
                const int k = 2 * a + s;
                const F8 pj = across(phi, c, f, k);
                const F8 d = s ? pj - c : c - pj;
                const F8 t1 = 0.5f * (gi[c1] + across(grad[c1], gi[c1], f, k));
                const F8 t2 = 0.5f * (gi[c2] + across(grad[c2], gi[c2], f, k));
                const F8 len2 = (d * d + t1 * t1) + t2 * t2;
                face[s] = simd::keep(len2 > 0.f, d / simd::sqrt(len2));
            }
            sum = sum + (face[1] - face[0]);
        }
        float* out = kappa + 8 * r;
        simd::store(out, simd::keep(simd::laneMask8(fast), sum * invDx));
        for (unsigned rest = near & ~fast; rest; rest &= rest - 1) {
            const unsigned z = unsigned(__builtin_ctz(rest));
            out[z] = compactCurvatureAt(band, rows.voxel[8 * r + z]) * invDx;
        }
    }
}

/// The lowest n set bits of `bits` (all where n >= their count, none where n <= 0).
CURVFLOW_INLINE unsigned lowestBits(unsigned bits, std::ptrdiff_t n) {
    unsigned rest = bits;
    for (std::ptrdiff_t k = 0; k < n && rest; ++k) rest &= rest - 1;
    return bits & ~rest;
}

template <class Isa>
CURVFLOW_INLINE void refitKernel(const RefitArgs& f, std::size_t lo, std::size_t hi,
                                 ChangeSums& sums) {
    // The arguments in locals: the stores into phi below could otherwise alias them.
    const InnerRows& rows = *f.rows;
    const std::uint8_t* const laneBits = rows.lanes.data();
    const std::int32_t *const first = rows.first.data(), *const voxel = rows.voxel.data();
    float* const bandPhi = f.bandPhi;
    float* const* const value = f.value;
    const float *const phi = f.phi, *const divNow = f.divNow, *const divTarget = f.divTarget,
                *const normGrad = f.normGrad, *const g = f.g, *const kappaC = f.kappaC;
    const double dt = f.dt, dx = f.dx, ripple = f.ripple;
    const double maxFloat = std::numeric_limits<float>::max();
    const std::size_t nRows = rows.rows();
    D4 maxAbs = simd::splatD4(sums.maxAbs);
    L4 bad = {0, 0, 0, 0}, used = {0, 0, 0, 0};
    double sumSq = sums.sumSq;
    for (std::size_t r = rows.rowOf(lo); r < nRows && std::size_t(first[r]) < hi; ++r) {
        unsigned lanes = laneBits[r];
        const std::ptrdiff_t k0 = first[r];
        if (k0 < std::ptrdiff_t(lo) || k0 + popcount64(lanes) > std::ptrdiff_t(hi)) {
            // a row across the ends of [lo, hi): its inner voxels with index in [lo, hi)
            lanes = lowestBits(lanes, std::ptrdiff_t(hi) - k0) &
                    ~lowestBits(lanes, std::ptrdiff_t(lo) - k0);
        }
        for (unsigned h = 0; h < 8; h += 4) {
            const unsigned bits = (lanes >> h) & 0xfu;
            if (bits == 0) continue;
            const std::size_t o = 8 * r + h;
            const F4 pf = simd::loadF4(phi + o);
            const D4 p = simd::asD4(pf);
            const D4 now = simd::loadF4AsD4(divNow + o);
            D4 force = now - simd::loadF4AsD4(divTarget + o);
            const D4 absP = simd::abs(p);
            if (g) {  // odd-even damping, near the interface, edge-stopped
                const D4 damp = simd::loadF4AsD4(g + o) * (simd::loadF4AsD4(kappaC + o) - now);
                force = simd::blend<Isa>(absP < ripple, force + damp, force);
            }
            const F4 inc = simd::toFloat((dt * simd::loadF4AsD4(normGrad + o)) * force);
            const F4 q = pf + inc;
            for (unsigned rest = bits; rest; rest &= rest - 1) {
                const unsigned l = unsigned(__builtin_ctz(rest));
                const std::size_t i = std::size_t(voxel[o + l]);
                bandPhi[i] = q[l];
                *value[i] = q[l];
            }
            const L4 in = simd::laneMask4(bits);
            const L4 isFinite = simd::abs(simd::asD4(q)) <= maxFloat;
            bad = bad | (in & ~isFinite);
            const L4 use = in & isFinite & (absP < dx);
            const D4 dv = simd::keep(use, simd::asD4(inc) / dx);
            maxAbs = simd::max<Isa>(maxAbs, simd::abs(dv));
            // voxel by voxel in inner order (a voxel not counted adds +0, which changes no sum)
            const D4 sq = dv * dv;
            sumSq = (((sumSq + sq[0]) + sq[1]) + sq[2]) + sq[3];
            used = used - use;  // + 1 where used (a set mask lane is -1)
        }
    }
    sums.maxAbs = std::max(std::max(maxAbs[0], maxAbs[1]), std::max(maxAbs[2], maxAbs[3]));
    sums.sumSq = sumSq;
    sums.count += std::size_t(used[0] + used[1] + used[2] + used[3]);
    sums.finite = sums.finite && (bad[0] | bad[1] | bad[2] | bad[3]) == 0;
}

// ---- the two instantiations ----

void normalsPlain(const FlatBand& band, const InnerRows& rows, double invDx,
                  const NormalsOut& out, std::size_t b, std::size_t e) {
    normalsKernel<simd::Plain>(band, rows, invDx, out, b, e);
}
void weightsPlain(const InnerRows& rows, const float* g, float* w, std::size_t b, std::size_t e) {
    weightsKernel<simd::Plain>(rows, g, w, b, e);
}
void diffusePlain(const InnerRows& rows, const float* w, const NormalField& n, NormalField& out,
                  std::size_t b, std::size_t e) {
    diffuseKernel<simd::Plain>(rows, w, n, out, b, e);
}
void conductancePlain(const InnerRows& rows, const NormalField& n, float inv2mu2, float* g,
                      std::size_t b, std::size_t e) {
    conductanceKernel<simd::Plain>(rows, n, inv2mu2, g, b, e);
}
void divergencePlain(const InnerRows& rows, const NormalField& n, float invDx, float* div,
                     std::size_t b, std::size_t e) {
    divergenceKernel<simd::Plain>(rows, n, invDx, div, b, e);
}
void compactPlain(const FlatBand& band, const InnerRows& rows, const float* phi,
                  const NormalField& grad, float limit, float invDx, float* kappa,
                  std::size_t b, std::size_t e) {
    compactKernel<simd::Plain>(band, rows, phi, grad, limit, invDx, kappa, b, e);
}
void refitPlain(const RefitArgs& args, std::size_t lo, std::size_t hi, ChangeSums& sums) {
    refitKernel<simd::Plain>(args, lo, hi, sums);
}
const FlowKernels kPlain = {normalsPlain,     weightsPlain,    diffusePlain, conductancePlain,
                            divergencePlain, compactPlain, refitPlain};

#if CURVFLOW_X86
CURVFLOW_TARGET_AVX2 void normalsAvx2(const FlatBand& band, const InnerRows& rows, double invDx,
                                      const NormalsOut& out, std::size_t b, std::size_t e) {
    normalsKernel<simd::Avx2>(band, rows, invDx, out, b, e);
}
CURVFLOW_TARGET_AVX2 void weightsAvx2(const InnerRows& rows, const float* g, float* w,
                                      std::size_t b, std::size_t e) {
    weightsKernel<simd::Avx2>(rows, g, w, b, e);
}
CURVFLOW_TARGET_AVX2 void diffuseAvx2(const InnerRows& rows, const float* w, const NormalField& n,
                                      NormalField& out, std::size_t b, std::size_t e) {
    diffuseKernel<simd::Avx2>(rows, w, n, out, b, e);
}
CURVFLOW_TARGET_AVX2 void conductanceAvx2(const InnerRows& rows, const NormalField& n,
                                          float inv2mu2, float* g, std::size_t b, std::size_t e) {
    conductanceKernel<simd::Avx2>(rows, n, inv2mu2, g, b, e);
}
CURVFLOW_TARGET_AVX2 void divergenceAvx2(const InnerRows& rows, const NormalField& n, float invDx,
                                         float* div, std::size_t b, std::size_t e) {
    divergenceKernel<simd::Avx2>(rows, n, invDx, div, b, e);
}
CURVFLOW_TARGET_AVX2 void compactAvx2(const FlatBand& band, const InnerRows& rows,
                                      const float* phi, const NormalField& grad, float limit,
                                      float invDx, float* kappa, std::size_t b, std::size_t e) {
    compactKernel<simd::Avx2>(band, rows, phi, grad, limit, invDx, kappa, b, e);
}
CURVFLOW_TARGET_AVX2 void refitAvx2(const RefitArgs& args, std::size_t lo, std::size_t hi,
                                    ChangeSums& sums) {
    refitKernel<simd::Avx2>(args, lo, hi, sums);
}
const FlowKernels kAvx2 = {normalsAvx2,     weightsAvx2, diffuseAvx2, conductanceAvx2,
                           divergenceAvx2, compactAvx2, refitAvx2};
#endif
}  // namespace

const FlowKernels& flowKernels(simd::Isa isa) {
#if CURVFLOW_X86
    if (isa == simd::Isa::Avx2) return kAvx2;
#endif
    (void)isa;
    return kPlain;
}

}  // namespace curvflow::levelset::detail
