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
/// Lanes that are not inner voxels (not active ones, for the normals) compute something
/// (branches per lane would cost more) and are then masked: the output there is +0, or the
/// value the lane had (the diffusion), finite either way. A neighbour that is not an inner
/// voxel is read as such a finite value and either masked or weighed by +0 (adding +-0 to a
/// sum that is not -0 leaves its bits as they are).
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
using simd::I4;
using simd::I8;
using simd::L4;

// ---- rows and their neighbours ----

/// The rows holding the six face neighbours of row r (-x, +x, -y, +y, -z, +z).
struct Faces {
    std::size_t q[6];
};
CURVFLOW_INLINE Faces facesOf(const BandRows& band, std::size_t r) {
    Faces f;
    for (int k = 0; k < 6; ++k) f.q[k] = std::size_t(band.nb[std::size_t(k)][r]);
    return f;
}
/// Per face, bit z set where lane z's neighbour is set in `mask` (lane bits per row: the
/// active or the inner voxels); along z the lane below or above, across the row's ends the
/// last lane of the row below, the first of the row above.
CURVFLOW_INLINE void faceBits(const std::uint8_t* mask, std::size_t r, const Faces& f,
                              unsigned (&bits)[6]) {
    const unsigned own = mask[r];
    for (int k = 0; k < 4; ++k) bits[k] = mask[f.q[k]];
    bits[4] = ((own << 1) | (unsigned(mask[f.q[4]]) >> 7)) & 0xffu;
    bits[5] = (own >> 1) | ((unsigned(mask[f.q[5]]) & 1u) << 7);
}
/// The values of `field` across face k of the eight voxels c (of one row) of that field,
/// whatever the neighbour is.
CURVFLOW_INLINE F8 across(const float* field, F8 c, const Faces& f, int k) {
    if (k < 4) return simd::loadF8(field + 8 * f.q[k]);
    if (k == 4) return simd::shiftInFirst(c, field[8 * f.q[4] + 7]);
    return simd::shiftInLast(c, field[8 * f.q[5]]);
}
/// The same, but the voxel itself where the neighbour's bit is not set.
template <class Isa>
CURVFLOW_INLINE F8 neighbour(const float* field, F8 c, const Faces& f, const unsigned (&bits)[6],
                             int k) {
    return simd::blend<Isa>(simd::laneMask8<Isa>(bits[k]), across(field, c, f, k), c);
}
/// The difference of `field` along axis a at the voxels c: (f+ - f-) * 0.5, one-sided f+ - f-
/// where one neighbour is missing (it reads as the voxel itself), 0 where both are.
template <class Isa>
CURVFLOW_INLINE F8 axisDiff(const float* field, F8 c, const Faces& f, const unsigned (&bits)[6],
                            int a) {
    const F8 d =
        neighbour<Isa>(field, c, f, bits, 2 * a + 1) - neighbour<Isa>(field, c, f, bits, 2 * a);
    return simd::blend<Isa>(simd::laneMask8<Isa>(bits[2 * a] & bits[2 * a + 1]), d * 0.5f, d);
}

// ---- the kernels ----

template <class Isa>
CURVFLOW_INLINE void normalsKernel(const BandRows& band, const float* phi, double invDx,
                                   const NormalsOut& out, std::size_t b, std::size_t e) {
    const std::uint8_t* active = band.active.data();
    float* n[3] = {out.n->x.data(), out.n->y.data(), out.n->z.data()};
    float* grad[3] = {nullptr, nullptr, nullptr};
    if (out.grad) {
        for (int a = 0; a < 3; ++a) grad[a] = (*out.grad)[a];
    }
    for (std::size_t r = b; r < e; ++r) {
        const Faces f = facesOf(band, r);
        unsigned bits[6];
        faceBits(active, r, f, bits);
        const F8 c = simd::loadF8(phi + 8 * r);
        // per axis the neighbours' values, the voxel's own where a neighbour is inactive
        F8 plus[3], minus[3];
        for (int a = 0; a < 3; ++a) {
            plus[a] = neighbour<Isa>(phi, c, f, bits, 2 * a + 1);
            minus[a] = neighbour<Isa>(phi, c, f, bits, 2 * a);
        }
        for (unsigned h = 0; h < 8; h += 4) {  // in doubles, four lanes at a time
            const std::size_t o = 8 * r + h;
            const unsigned bitsIn = (unsigned(active[r]) >> h) & 0xfu;
            if (bitsIn == 0) {  // no voxel: zeros (and no square root, no division)
                const F4 zero = {0.f, 0.f, 0.f, 0.f};
                for (int a = 0; a < 3; ++a) simd::store(n[a] + o, zero);
                simd::store(out.normGrad + o, zero);
                if (out.grad) {
                    for (int a = 0; a < 3; ++a) simd::store(grad[a] + o, zero);
                }
                continue;
            }
            const L4 in = simd::laneMask4(bitsIn);
            D4 g[3];
            for (int a = 0; a < 3; ++a) {
                const F4 p = h ? simd::high4(plus[a]) : simd::low4(plus[a]);
                const F4 m = h ? simd::high4(minus[a]) : simd::low4(minus[a]);
                const unsigned both = ((bits[2 * a] & bits[2 * a + 1]) >> h) & 0xfu;
                const D4 w =
                    simd::blend<Isa>(simd::laneMask4(both), simd::splatD4(0.5), simd::splatD4(1.0));
                g[a] = simd::keep(in, w * (simd::asD4(p) - simd::asD4(m)));
            }
            const D4 len = simd::sqrt((g[0] * g[0] + g[1] * g[1]) + g[2] * g[2]);
            const L4 ok =
                simd::gt<Isa>(len, D4{}) &
                simd::lt<Isa>(len, simd::splatD4(std::numeric_limits<double>::infinity()));
            const D4 inv = 1.0 / len;  // one division, three products
            for (int a = 0; a < 3; ++a)
                simd::store(n[a] + o, simd::toFloat(simd::keep(ok, g[a] * inv)));
            simd::store(out.normGrad + o, simd::toFloat(simd::keep(ok, len * invDx)));
            if (out.grad) {
                for (int a = 0; a < 3; ++a) simd::store(grad[a] + o, simd::toFloat(g[a]));
            }
        }
    }
}

template <class Isa>
CURVFLOW_INLINE void weightsKernel(const BandRows& band, const InnerBand& inner, const float* g,
                                   float* w, std::size_t b, std::size_t e) {
    const std::uint8_t* lanes = inner.lanes.data();
    for (std::size_t r = b; r < e; ++r) {
        const Faces f = facesOf(band, r);
        unsigned bits[6];
        faceBits(lanes, r, f, bits);
        const unsigned own = lanes[r];
        F8 gf[6];  // the face conductances, +0 where either voxel is not an inner voxel
        if (g) {
            const F8 gi = simd::loadF8(g + 8 * r);
            for (int k = 0; k < 6; ++k) {
                gf[k] = simd::keep(simd::laneMask8<Isa>(bits[k] & own),
                                   0.5f * (gi + across(g, gi, f, k)));
            }
        } else {
            for (int k = 0; k < 6; ++k)
                gf[k] = simd::keep(simd::laneMask8<Isa>(bits[k] & own), simd::splatF8(1.f));
        }
        F8 sum = {};
        for (int k = 0; k < 6; ++k) sum = sum + gf[k];
        float* wr = w + 32 * r;
        simd::store(wr, 1.f - kNormalDt * sum);
        for (int a = 0; a < 3; ++a) simd::store(wr + 8 * (1 + a), kNormalDt * gf[2 * a + 1]);
    }
}

template <class Isa>
CURVFLOW_INLINE void diffuseKernel(const BandRows& band, const InnerBand& inner, const float* w,
                                   const NormalField& n, NormalField& out, std::size_t b,
                                   std::size_t e) {
    for (std::size_t i = b; i < e; ++i) {
        const std::size_t r = std::size_t(inner.rows[i]);
        const Faces f = facesOf(band, r);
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
        const I8 ok = simd::gt<Isa>(len2, F8{}) & simd::laneMask8<Isa>(inner.lanes[r]);
        const F8 inv = simd::blend<Isa>(ok, 1.f / simd::sqrt(len2), simd::splatF8(1.f));
        for (int k = 0; k < 3; ++k)
            simd::store(out[k] + 8 * r, simd::blend<Isa>(ok, m[k] * inv, c[k]));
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
    const I8 in = simd::ge<Isa>(x, simd::splatF8(kExpLow));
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
CURVFLOW_INLINE void conductanceKernel(const BandRows& band, const InnerBand& inner,
                                       const NormalField& n, float inv2mu2, float* g, std::size_t b,
                                       std::size_t e) {
    for (std::size_t i = b; i < e; ++i) {
        const std::size_t r = std::size_t(inner.rows[i]);
        const Faces f = facesOf(band, r);
        unsigned bits[6];
        faceBits(inner.lanes.data(), r, f, bits);
        F8 c[3];
        for (int k = 0; k < 3; ++k) c[k] = simd::loadF8(n[k] + 8 * r);
        F8 v2 = {};
        for (int a = 0; a < 3; ++a) {
            for (int k = 0; k < 3; ++k) {
                const F8 d = axisDiff<Isa>(n[k], c[k], f, bits, a);
                v2 = v2 + d * d;
            }
        }
        simd::store(g + 8 * r, simd::keep(simd::laneMask8<Isa>(inner.lanes[r]),
                                          expNonPositive<Isa>(-v2 * inv2mu2)));
    }
}

template <class Isa>
CURVFLOW_INLINE void divergenceKernel(const BandRows& band, const InnerBand& inner,
                                      const NormalField& n, float invDx, float* div, std::size_t b,
                                      std::size_t e) {
    for (std::size_t i = b; i < e; ++i) {
        const std::size_t r = std::size_t(inner.rows[i]);
        const Faces f = facesOf(band, r);
        unsigned bits[6];
        faceBits(inner.lanes.data(), r, f, bits);
        F8 d = {};
        for (int a = 0; a < 3; ++a)
            d = d + axisDiff<Isa>(n[a], simd::loadF8(n[a] + 8 * r), f, bits, a);
        simd::store(div + 8 * r, simd::keep(simd::laneMask8<Isa>(inner.lanes[r]), d * invDx));
    }
}

template <class Isa>
CURVFLOW_INLINE void compactKernel(const BandRows& band, const InnerBand& inner, const float* phi,
                                   const NormalField& grad, float limit, float invDx, float* kappa,
                                   std::size_t b, std::size_t e) {
    for (std::size_t i = b; i < e; ++i) {
        const std::size_t r = std::size_t(inner.rows[i]);
        const F8 c = simd::loadF8(phi + 8 * r);
        const unsigned near =
            simd::bitsOfMask(simd::lt<Isa>(simd::abs(c), simd::splatF8(limit))) & inner.lanes[r];
        if (near == 0) {
            simd::store(kappa + 8 * r, F8{});
            continue;
        }
        const Faces f = facesOf(band, r);
        unsigned bits[6];  // where a voxel is across the face (an active one)
        faceBits(band.active.data(), r, f, bits);
        F8 gi[3];
        for (int a = 0; a < 3; ++a) gi[a] = simd::loadF8(grad[a] + 8 * r);
        // the central normal's 1 / |grad phi|, for the faces without a voxel across
        const F8 gl = simd::sqrt((gi[0] * gi[0] + gi[1] * gi[1]) + gi[2] * gi[2]);
        const F8 inv = simd::keep(simd::gt<Isa>(gl, F8{}), 1.f / gl);
        F8 sum = {};
        for (int a = 0; a < 3; ++a) {
            const int c1 = a == 0 ? 1 : 0, c2 = a == 2 ? 1 : 2;  // the other two axes, ascending
            F8 face[2];
            for (int s = 0; s < 2; ++s) {
                const int k = 2 * a + s;
                const F8 pj = across(phi, c, f, k);
                const F8 d = s ? pj - c : c - pj;
                const F8 t1 = 0.5f * (gi[c1] + across(grad[c1], gi[c1], f, k));
                const F8 t2 = 0.5f * (gi[c2] + across(grad[c2], gi[c2], f, k));
                const F8 len2 = (d * d + t1 * t1) + t2 * t2;
                face[s] = simd::blend<Isa>(
                    simd::laneMask8<Isa>(bits[k]),
                    simd::keep(simd::gt<Isa>(len2, F8{}), d / simd::sqrt(len2)), gi[a] * inv);
            }
            sum = sum + (face[1] - face[0]);
        }
        simd::store(kappa + 8 * r, simd::keep(simd::laneMask8<Isa>(near), sum * invDx));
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
    const InnerBand& inner = *f.inner;
    const std::uint8_t* const laneBits = inner.lanes.data();
    const std::int32_t *const rows = inner.rows.data(), *const first = inner.first.data();
    float* const* const data = f.band->data.data();
    float* const phi = f.phi;
    const float *const divNow = f.divNow, *const divTarget = f.divTarget,
                       *const normGrad = f.normGrad, *const g = f.g, *const kappaC = f.kappaC;
    const D4 dt = {f.dt, f.dt, f.dt, f.dt}, dx = {f.dx, f.dx, f.dx, f.dx},
             ripple = {f.ripple, f.ripple, f.ripple, f.ripple},
             maxFloat = simd::splatD4(std::numeric_limits<float>::max());
    const std::size_t entries = inner.rows.size();
    D4 maxAbs = simd::splatD4(sums.maxAbs);
    L4 bad = {0, 0, 0, 0}, used = {0, 0, 0, 0};
    double sumSq = sums.sumSq;
    for (std::size_t i = inner.entryOf(lo); i < entries && std::size_t(first[i]) < hi; ++i) {
        const std::size_t r = std::size_t(rows[i]);
        unsigned lanes = laneBits[r];
        const std::ptrdiff_t k0 = first[i];
        // a row across the ends of [lo, hi): its inner voxels with index in [lo, hi), written
        // lane by lane (the rest of the row is another block's)
        const bool shared = k0 < std::ptrdiff_t(lo) || k0 + popcount64(lanes) > std::ptrdiff_t(hi);
        if (shared) {
            lanes = lowestBits(lanes, std::ptrdiff_t(hi) - k0) &
                    ~lowestBits(lanes, std::ptrdiff_t(lo) - k0);
        }
        for (unsigned h = 0; h < 8; h += 4) {
            const unsigned bits = (lanes >> h) & 0xfu;
            if (bits == 0) continue;
            const std::size_t o = 8 * r + h;
            F4 pf = {0.f, 0.f, 0.f, 0.f};
            if (shared) {  // (the other lanes may be written by another block meanwhile)
                for (unsigned rest = bits; rest; rest &= rest - 1) {
                    pf[__builtin_ctz(rest)] = phi[o + unsigned(__builtin_ctz(rest))];
                }
            } else {
                pf = simd::loadF4(phi + o);
            }
            const D4 p = simd::asD4(pf);
            const D4 now = simd::loadF4AsD4(divNow + o);
            D4 force = now - simd::loadF4AsD4(divTarget + o);
            const D4 absP = simd::abs(p);
            if (g) {  // odd-even damping, near the interface, edge-stopped
                const D4 damp = simd::loadF4AsD4(g + o) * (simd::loadF4AsD4(kappaC + o) - now);
                force = simd::blend<Isa>(simd::lt<Isa>(absP, ripple), force + damp,
                                         force);
            }
            const F4 inc = simd::toFloat((dt * simd::loadF4AsD4(normGrad + o)) * force);
            const F4 q = pf + inc;
            float* leaf = data[r] + h;
            if (shared) {
                for (unsigned rest = bits; rest; rest &= rest - 1) {
                    const unsigned l = unsigned(__builtin_ctz(rest));
                    phi[o + l] = q[l];
                    leaf[l] = q[l];
                }
            } else {  // the whole half row: the lanes not refit keep their bits
                const F4 v = simd::blend<Isa>(simd::laneMaskF4(bits), q, pf);
                simd::store(phi + o, v);
                simd::store(leaf, v);
            }
            const L4 in = simd::laneMask4(bits);
            const L4 isFinite = simd::le<Isa>(simd::abs(simd::asD4(q)), maxFloat);
            bad = bad | (in & ~isFinite);
            const L4 use = in & isFinite & simd::lt<Isa>(absP, dx);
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

void normalsPlain(const BandRows& band, const float* phi, double invDx, const NormalsOut& out,
                  std::size_t b, std::size_t e) {
    normalsKernel<simd::Plain>(band, phi, invDx, out, b, e);
}
void weightsPlain(const BandRows& band, const InnerBand& inner, const float* g, float* w,
                  std::size_t b, std::size_t e) {
    weightsKernel<simd::Plain>(band, inner, g, w, b, e);
}
void diffusePlain(const BandRows& band, const InnerBand& inner, const float* w,
                  const NormalField& n, NormalField& out, std::size_t b, std::size_t e) {
    diffuseKernel<simd::Plain>(band, inner, w, n, out, b, e);
}
void conductancePlain(const BandRows& band, const InnerBand& inner, const NormalField& n,
                      float inv2mu2, float* g, std::size_t b, std::size_t e) {
    conductanceKernel<simd::Plain>(band, inner, n, inv2mu2, g, b, e);
}
void divergencePlain(const BandRows& band, const InnerBand& inner, const NormalField& n,
                     float invDx, float* div, std::size_t b, std::size_t e) {
    divergenceKernel<simd::Plain>(band, inner, n, invDx, div, b, e);
}
void compactPlain(const BandRows& band, const InnerBand& inner, const float* phi,
                  const NormalField& grad, float limit, float invDx, float* kappa, std::size_t b,
                  std::size_t e) {
    compactKernel<simd::Plain>(band, inner, phi, grad, limit, invDx, kappa, b, e);
}
void refitPlain(const RefitArgs& args, std::size_t lo, std::size_t hi, ChangeSums& sums) {
    refitKernel<simd::Plain>(args, lo, hi, sums);
}
const FlowKernels kPlain = {normalsPlain,    weightsPlain, diffusePlain, conductancePlain,
                            divergencePlain, compactPlain, refitPlain};

#if CURVFLOW_X86
CURVFLOW_TARGET_AVX2 void normalsAvx2(const BandRows& band, const float* phi, double invDx,
                                      const NormalsOut& out, std::size_t b, std::size_t e) {
    normalsKernel<simd::Avx2>(band, phi, invDx, out, b, e);
}
CURVFLOW_TARGET_AVX2 void weightsAvx2(const BandRows& band, const InnerBand& inner, const float* g,
                                      float* w, std::size_t b, std::size_t e) {
    weightsKernel<simd::Avx2>(band, inner, g, w, b, e);
}
CURVFLOW_TARGET_AVX2 void diffuseAvx2(const BandRows& band, const InnerBand& inner, const float* w,
                                      const NormalField& n, NormalField& out, std::size_t b,
                                      std::size_t e) {
    diffuseKernel<simd::Avx2>(band, inner, w, n, out, b, e);
}
CURVFLOW_TARGET_AVX2 void conductanceAvx2(const BandRows& band, const InnerBand& inner,
                                          const NormalField& n, float inv2mu2, float* g,
                                          std::size_t b, std::size_t e) {
    conductanceKernel<simd::Avx2>(band, inner, n, inv2mu2, g, b, e);
}
CURVFLOW_TARGET_AVX2 void divergenceAvx2(const BandRows& band, const InnerBand& inner,
                                         const NormalField& n, float invDx, float* div,
                                         std::size_t b, std::size_t e) {
    divergenceKernel<simd::Avx2>(band, inner, n, invDx, div, b, e);
}
CURVFLOW_TARGET_AVX2 void compactAvx2(const BandRows& band, const InnerBand& inner,
                                      const float* phi, const NormalField& grad, float limit,
                                      float invDx, float* kappa, std::size_t b, std::size_t e) {
    compactKernel<simd::Avx2>(band, inner, phi, grad, limit, invDx, kappa, b, e);
}
CURVFLOW_TARGET_AVX2 void refitAvx2(const RefitArgs& args, std::size_t lo, std::size_t hi,
                                    ChangeSums& sums) {
    refitKernel<simd::Avx2>(args, lo, hi, sums);
}
const FlowKernels kAvx2 = {normalsAvx2,    weightsAvx2, diffuseAvx2, conductanceAvx2,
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
