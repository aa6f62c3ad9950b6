// SPDX-License-Identifier: Apache-2.0
/// @file curvature/util/lanes.h
/// @brief Lane types for vector kernels written once and instantiated plainly and for AVX2.
///
/// Internal: included by kernel sources only, never by a public header.
///
/// A kernel is a template over an instantiation tag (Plain or Avx2), always inlined, whose
/// arithmetic is on the lane types below (GCC/Clang vector extensions: + - * / and comparisons
/// act lane by lane), plus the helpers of this file. It is then instantiated twice:
///
///   template <class Isa> CURVFLOW_INLINE void fooKernel(...) { ... }
///   void fooPlain(...) { fooKernel<simd::Plain>(...); }
///   CURVFLOW_TARGET_AVX2 void fooAvx2(...) { fooKernel<simd::Avx2>(...); }
///
/// and the caller picks one by simd::active() (curvature/util/simd.h). Both instantiations
/// perform the same IEEE operations in the same order, so they give the same bits, provided
/// the compiler fuses no multiply-add in one and not the other. That is why every source that
/// includes this header is compiled with
///   -ffp-contract=off   no fused multiply-adds except the explicit simd::fma below;
///   -fno-math-errno     sqrt need not set errno, so the per-lane square roots vectorize
///                       (the values are the same: sqrt is correctly rounded either way);
/// (CMakeLists.txt, curvflow_exact_fp()), which also defines CURVFLOW_EXACT_FP: without it
/// this header refuses to compile.
#pragma once

#if !defined(CURVFLOW_EXACT_FP)
#error "a source using curvature/util/lanes.h must be listed in curvflow_exact_fp() (CMakeLists.txt): it needs -ffp-contract=off"
#endif

#include <cmath>
#include <cstdint>
#include <cstring>

#include "curvature/util/simd.h"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define CURVFLOW_X86 1
#include <immintrin.h>
#else
#define CURVFLOW_X86 0
#endif

/// Every helper a kernel calls is inlined into the kernel's two instantiations, so lane
/// vectors never cross a call between differently compiled functions.
#define CURVFLOW_INLINE __attribute__((always_inline)) inline
#if CURVFLOW_X86
/// The AVX2 instantiation's function attribute (AVX2 and FMA: simd::Isa::Avx2).
#define CURVFLOW_TARGET_AVX2 __attribute__((target("avx2,fma")))
#endif

namespace curvflow::simd {

// ---- lane types --------------------------------------------------------------------------

/// Eight floats, four doubles (one 256-bit register each on AVX2), and their masks: a
/// comparison gives, per lane, all bits set (true) or none.
typedef float F8 __attribute__((vector_size(32)));
typedef std::int32_t I8 __attribute__((vector_size(32)));
typedef double D4 __attribute__((vector_size(32)));
typedef std::int64_t L4 __attribute__((vector_size(32)));
/// Four floats and their mask (a D4's worth of floats).
typedef float F4 __attribute__((vector_size(16)));
typedef std::int32_t I4 __attribute__((vector_size(16)));
/// Eight doubles (two registers on AVX2): an F8 row in double precision.
typedef double D8 __attribute__((vector_size(64)));

/// The instantiation tags.
struct Plain {
    static constexpr bool kAvx2 = false;
};
struct Avx2 {
    static constexpr bool kAvx2 = true;
};

// Some helpers take the tag: where GCC's generic lowering of a vector operation is poor in
// one instantiation, they spell it out there (AVX2: the one instruction, through GCC's
// builtin; plain: the operation on 16-byte halves, since without AVX GCC 12 lowers a 32-byte
// comparison or `m ? a : b` into a branch per lane). The result is the same bits in both.

// ---- loads and stores (unaligned) --------------------------------------------------------

CURVFLOW_INLINE F8 loadF8(const float* p) { F8 v; std::memcpy(&v, p, sizeof v); return v; }
CURVFLOW_INLINE F4 loadF4(const float* p) { F4 v; std::memcpy(&v, p, sizeof v); return v; }
CURVFLOW_INLINE D4 loadD4(const double* p) { D4 v; std::memcpy(&v, p, sizeof v); return v; }
CURVFLOW_INLINE I8 loadI8(const std::int32_t* p) { I8 v; std::memcpy(&v, p, sizeof v); return v; }
CURVFLOW_INLINE void store(float* p, F8 v) { std::memcpy(p, &v, sizeof v); }
CURVFLOW_INLINE void store(float* p, F4 v) { std::memcpy(p, &v, sizeof v); }
CURVFLOW_INLINE void store(double* p, D4 v) { std::memcpy(p, &v, sizeof v); }
CURVFLOW_INLINE void store(std::int32_t* p, I8 v) { std::memcpy(p, &v, sizeof v); }
/// Four consecutive floats as doubles (built lane by lane, which GCC compiles to one
/// conversion from memory, where a conversion of the loaded F4 becomes two halves).
CURVFLOW_INLINE D4 loadF4AsD4(const float* p) { return D4{p[0], p[1], p[2], p[3]}; }

// ---- broadcasts (exact: -0 stays -0) -----------------------------------------------------
// For loop-invariant values: GCC 12 lowers the returned initialiser into inserts, which a
// loop then hoists; a broadcast inside a loop is written as a local initialiser (below).

CURVFLOW_INLINE F8 splatF8(float x) { return F8{x, x, x, x, x, x, x, x}; }
CURVFLOW_INLINE D4 splatD4(double x) { return D4{x, x, x, x}; }
/// *p in every lane. AVX2: one broadcast load, where GCC would load a whole row of such
/// values and permute each out.
template <class Isa>
CURVFLOW_INLINE D4 broadcastFor(const double* p) {
#if CURVFLOW_X86 && !defined(__clang__)
    if constexpr (Isa::kAvx2) return (D4)__builtin_ia32_vbroadcastsd256(p);
#endif
    return D4{*p, *p, *p, *p};
}

// ---- bit views (no conversion) -----------------------------------------------------------

CURVFLOW_INLINE I8 bitsOf(F8 v) { return (I8)v; }
CURVFLOW_INLINE L4 bitsOf(D4 v) { return (L4)v; }
CURVFLOW_INLINE I4 bitsOf(F4 v) { return (I4)v; }
CURVFLOW_INLINE F8 floatsOf(I8 v) { return (F8)v; }
CURVFLOW_INLINE D4 doublesOf(L4 v) { return (D4)v; }
CURVFLOW_INLINE F4 floatsOf(I4 v) { return (F4)v; }

// ---- halves, joins and lane movement (pure data movement) --------------------------------

/// The low and the high four lanes of eight; eight from two fours.
CURVFLOW_INLINE F4 low4(F8 v) { return __builtin_shufflevector(v, v, 0, 1, 2, 3); }
CURVFLOW_INLINE F4 high4(F8 v) { return __builtin_shufflevector(v, v, 4, 5, 6, 7); }
CURVFLOW_INLINE I4 low4(I8 v) { return __builtin_shufflevector(v, v, 0, 1, 2, 3); }
CURVFLOW_INLINE I4 high4(I8 v) { return __builtin_shufflevector(v, v, 4, 5, 6, 7); }
CURVFLOW_INLINE I8 join(I4 lo, I4 hi) {
    return __builtin_shufflevector(lo, hi, 0, 1, 2, 3, 4, 5, 6, 7);
}
/// {a, b, c, d}, built as two halves: GCC compiles the element-wise initialiser of a
/// 32-byte vector into a half-width store and a full-width reload (a store-forwarding stall).
CURVFLOW_INLINE D4 joinD4(double a, double b, double c, double d) {
    typedef double D2 __attribute__((vector_size(16)));
    const D2 lo = {a, b}, hi = {c, d};
    return __builtin_shufflevector(lo, hi, 0, 1, 2, 3);
}
/// Lane i of the result is lane (idx[i] mod 8) of v: a permutation chosen at run time (one
/// vpermps on AVX2).
CURVFLOW_INLINE F8 permute(F8 v, I8 idx) {
#if defined(__clang__)
    F8 r;
    for (int i = 0; i < 8; ++i) r[i] = v[idx[i] & 7];
    return r;
#else
    return __builtin_shuffle(v, idx & 7);
#endif
}
/// The lanes moved up by one, `x` into lane 0: {x, v0, .., v6}. (x is broadcast here, not by
/// splatF8: GCC 12 lowers a 32-byte vector returned from a helper compiled without AVX into
/// four inserts, where this local one becomes one broadcast.)
CURVFLOW_INLINE F8 shiftInFirst(F8 v, float x) {
    const F8 xs = {x, x, x, x, x, x, x, x};
    return __builtin_shufflevector(v, xs, 8, 0, 1, 2, 3, 4, 5, 6);
}
/// The lanes moved down by one, `x` into lane 7: {v1, .., v7, x}.
CURVFLOW_INLINE F8 shiftInLast(F8 v, float x) {
    const F8 xs = {x, x, x, x, x, x, x, x};
    return __builtin_shufflevector(v, xs, 1, 2, 3, 4, 5, 6, 7, 8);
}

// ---- comparisons: lt, le, gt, ge, eq<Isa>(a, b) for F8 and D4 ----------------------------

namespace lanes {
typedef double D2 __attribute__((vector_size(16)));
struct Lt { template <class V> CURVFLOW_INLINE static auto of(V a, V b) { return a < b; } };
struct Le { template <class V> CURVFLOW_INLINE static auto of(V a, V b) { return a <= b; } };
struct Gt { template <class V> CURVFLOW_INLINE static auto of(V a, V b) { return a > b; } };
struct Ge { template <class V> CURVFLOW_INLINE static auto of(V a, V b) { return a >= b; } };
struct Eq { template <class V> CURVFLOW_INLINE static auto of(V a, V b) { return a == b; } };
template <class Isa, class Op>
CURVFLOW_INLINE I8 compare(F8 a, F8 b) {
    if constexpr (Isa::kAvx2) {
        return Op::of(a, b);
    } else {
        return join(Op::of(low4(a), low4(b)), Op::of(high4(a), high4(b)));
    }
}
template <class Isa, class Op>
CURVFLOW_INLINE L4 compare(D4 a, D4 b) {
    if constexpr (Isa::kAvx2) {
        return Op::of(a, b);
    } else {
        const D2 alo = {a[0], a[1]}, ahi = {a[2], a[3]}, blo = {b[0], b[1]}, bhi = {b[2], b[3]};
        const auto lo = Op::of(alo, blo), hi = Op::of(ahi, bhi);
        return L4{lo[0], lo[1], hi[0], hi[1]};
    }
}
}  // namespace lanes
template <class Isa, class V>
CURVFLOW_INLINE auto lt(V a, V b) { return lanes::compare<Isa, lanes::Lt>(a, b); }
template <class Isa, class V>
CURVFLOW_INLINE auto le(V a, V b) { return lanes::compare<Isa, lanes::Le>(a, b); }
template <class Isa, class V>
CURVFLOW_INLINE auto gt(V a, V b) { return lanes::compare<Isa, lanes::Gt>(a, b); }
template <class Isa, class V>
CURVFLOW_INLINE auto ge(V a, V b) { return lanes::compare<Isa, lanes::Ge>(a, b); }
template <class Isa, class V>
CURVFLOW_INLINE auto eq(V a, V b) { return lanes::compare<Isa, lanes::Eq>(a, b); }

// ---- masks from and to bits: lane i set <-> bit i ----------------------------------------

CURVFLOW_INLINE I4 laneMaskF4(unsigned bits) {
    const I4 bit = {1, 2, 4, 8};
    return (bit & std::int32_t(bits)) == bit;
}
/// The four 32-bit masks as 64-bit masks (a float comparison steering double lanes), lane by
/// lane (GCC 12 compiles the vector conversion to two halves and an insert).
CURVFLOW_INLINE L4 widen(I4 m) { return L4{m[0], m[1], m[2], m[3]}; }
/// The four 64-bit masks as 32-bit masks (the reverse of widen).
CURVFLOW_INLINE I4 narrow(L4 m) { return __builtin_convertvector(m, I4); }
CURVFLOW_INLINE L4 laneMask4(unsigned bits) { return widen(laneMaskF4(bits)); }
template <class Isa>
CURVFLOW_INLINE I8 laneMask8(unsigned bits) {
    if constexpr (Isa::kAvx2) {
        const I8 bit = {1, 2, 4, 8, 16, 32, 64, 128};
        return (bit & std::int32_t(bits)) == bit;
    } else {
        return join(laneMaskF4(bits & 0xfu), laneMaskF4(bits >> 4));
    }
}
/// The bits of a mask, lane by lane (no movemask: a target-attributed helper could not be
/// inlined into the kernel template).
CURVFLOW_INLINE unsigned bitsOfMask(I8 m) {
    unsigned b = 0;
    for (int i = 0; i < 8; ++i) b |= unsigned(m[i] & 1) << i;
    return b;
}
CURVFLOW_INLINE unsigned bitsOfMask(L4 m) {
    unsigned b = 0;
    for (int i = 0; i < 4; ++i) b |= unsigned(m[i] & 1) << i;
    return b;
}

// ---- per-lane choice ---------------------------------------------------------------------

/// m ? a : b lane by lane (m from a comparison): AVX2's blend; (a & m) | (b & ~m) in the
/// plain instantiation.
template <class Isa>
CURVFLOW_INLINE F8 blend(I8 m, F8 a, F8 b) {
    if constexpr (Isa::kAvx2) {
        return m ? a : b;
    } else {
        return floatsOf((bitsOf(a) & m) | (bitsOf(b) & ~m));
    }
}
template <class Isa>
CURVFLOW_INLINE F4 blend(I4 m, F4 a, F4 b) {
    if constexpr (Isa::kAvx2) {
        return m ? a : b;
    } else {
        return floatsOf((bitsOf(a) & m) | (bitsOf(b) & ~m));
    }
}
template <class Isa>
CURVFLOW_INLINE D4 blend(L4 m, D4 a, D4 b) {
    if constexpr (Isa::kAvx2) {
        return m ? a : b;
    } else {
        return doublesOf((bitsOf(a) & m) | (bitsOf(b) & ~m));
    }
}
/// a where m, else +0 (an AND with the mask).
CURVFLOW_INLINE F8 keep(I8 m, F8 a) { return floatsOf(bitsOf(a) & m); }
CURVFLOW_INLINE D4 keep(L4 m, D4 a) { return doublesOf(bitsOf(a) & m); }
/// max(a, b) lane by lane, as std::max (a where neither is greater).
template <class Isa>
CURVFLOW_INLINE D4 max(D4 a, D4 b) { return blend<Isa>(lt<Isa>(a, b), b, a); }

// ---- arithmetic beyond + - * / -----------------------------------------------------------

/// Correctly rounded square roots, lane by lane (vectorized under -fno-math-errno).
CURVFLOW_INLINE F8 sqrt(F8 x) {
    F8 r;
    for (int i = 0; i < 8; ++i) r[i] = std::sqrt(x[i]);
    return r;
}
CURVFLOW_INLINE D4 sqrt(D4 x) {
    D4 r;
    for (int i = 0; i < 4; ++i) r[i] = std::sqrt(x[i]);
    return r;
}
/// |x| (clears the sign bit).
CURVFLOW_INLINE F8 abs(F8 x) { return floatsOf(bitsOf(x) & 0x7fffffff); }
CURVFLOW_INLINE D4 abs(D4 x) { return doublesOf(bitsOf(x) & 0x7fffffffffffffffLL); }
/// The one fused operation (-ffp-contract=off fuses nothing else): a * b + c rounded once.
/// The AVX2 instantiation issues the FMA instruction (GCC does not regather four scalar
/// std::fma into one in every loop nest of a large kernel); the plain one calls std::fma lane
/// by lane, glibc's fma: the instruction where the CPU has it, exact software otherwise
/// (slow, but only CPUs without FMA run the plain kernels outside of tests).
template <class Isa>
CURVFLOW_INLINE D4 fma(D4 a, D4 b, D4 c) {
#if CURVFLOW_X86 && !defined(__clang__)
    if constexpr (Isa::kAvx2) return (D4)__builtin_ia32_vfmaddpd256(a, b, c);
#endif
    D4 r;
    for (int i = 0; i < 4; ++i) r[i] = std::fma(a[i], b[i], c[i]);
    return r;
}

// ---- conversions (float -> double and int -> double exact; double -> float rounds to
// nearest) ---------------------------------------------------------------------------------

CURVFLOW_INLINE D4 toDouble(F4 x) { return __builtin_convertvector(x, D4); }
CURVFLOW_INLINE D4 toDouble(I4 x) { return __builtin_convertvector(x, D4); }
CURVFLOW_INLINE D8 toDouble(F8 x) { return __builtin_convertvector(x, D8); }
CURVFLOW_INLINE F4 toFloat(D4 x) { return __builtin_convertvector(x, F4); }
CURVFLOW_INLINE F8 toFloat(D8 x) { return __builtin_convertvector(x, F8); }
/// toDouble(F4) built lane by lane, which GCC 12 compiles to one conversion (the vector
/// conversion becomes two halves and an insert).
CURVFLOW_INLINE D4 asD4(F4 x) { return D4{x[0], x[1], x[2], x[3]}; }
/// toDouble with the one AVX2 conversion instruction in that instantiation.
template <class Isa>
CURVFLOW_INLINE D4 toDoubleFor(F4 x) {
#if CURVFLOW_X86 && !defined(__clang__)
    if constexpr (Isa::kAvx2) return (D4)__builtin_ia32_cvtps2pd256(x);
#endif
    return toDouble(x);
}
template <class Isa>
CURVFLOW_INLINE D4 toDoubleFor(I4 x) {
#if CURVFLOW_X86 && !defined(__clang__)
    if constexpr (Isa::kAvx2) return (D4)__builtin_ia32_cvtdq2pd256(x);
#endif
    return toDouble(x);
}
/// Four doubles to int32, truncated toward zero; every lane must be within the int range.
CURVFLOW_INLINE I4 truncToInt(D4 x) { return __builtin_convertvector(x, I4); }
/// floor(x) as int32, exact for |x| < 2^31: AVX2 rounds down and converts; the plain one
/// takes trunc(x) - (x < trunc(x)), with no libm call.
template <class Isa>
CURVFLOW_INLINE I4 floorToI4(D4 x) {
#if CURVFLOW_X86 && !defined(__clang__)
    if constexpr (Isa::kAvx2) return truncToInt((D4)__builtin_ia32_roundpd256(x, 0x1));
#endif
    const I4 t = truncToInt(x);
    return t + narrow(x < toDouble(t));
}

}  // namespace curvflow::simd
