// SPDX-License-Identifier: Apache-2.0
/// @file curvature/util/simd.h
/// @brief The one switch every vector kernel obeys: which instruction set it runs in.
///
/// Each vector kernel of curvflow (the probe's fetch and contraction, the batched curvature
/// measures, the level-set normal diffusion, refit, renormalisation and surface statistics) is
/// written once, as a template over its lane type (curvature/util/lanes.h), and instantiated
/// twice: plainly (portable code, whatever the compiler's baseline is) and for AVX2. Which of
/// the two runs is decided here, once per call of the kernel's entry point, never per voxel:
///
///   simd::active()        the instruction set kernels use now: cpuBest(), unless lowered
///                         by the environment variable CURVFLOW_SIMD=scalar at start-up,
///                         by setActive(), or by the `--simd` option of the `curvflow` program;
///   simd::ScopedIsa       lowers (or restores) it for a scope: how tests run both paths of a
///                         kernel on one machine and compare their bits.
///
/// Kernels that hold state (a probe, an evolver) read active() when they are built; change the
/// setting between runs, not while kernels run.
#pragma once

#include <cstdint>
#include <string>

namespace curvflow::simd {

/// @brief An instruction set a kernel can be instantiated for.
enum class Isa : std::uint8_t {
    Scalar = 0,  ///< the plain instantiation (portable; x86-64 baseline on x86)
    Avx2 = 1,    ///< x86-64 with AVX2 and FMA
};

/// @brief The best instruction set this CPU runs (Avx2 only on x86-64 with AVX2 and FMA).
Isa cpuBest();

/// @brief The instruction set every kernel uses now.
Isa active();

/// @brief Make `isa` the active one, clamped to cpuBest() (asking for AVX2 on a CPU without
/// it gives Scalar). @return the previous setting.
Isa setActive(Isa isa);

/// @brief Whether kernels run their AVX2 instantiation now.
inline bool avx2() { return active() == Isa::Avx2; }

/// @brief "scalar", "avx2".
const char* name(Isa isa);

/// @brief "scalar", "avx2" or "auto" (= cpuBest()).
/// @throw ConfigError naming `what` for any other text
Isa parse(const std::string& text, const char* what = "--simd");

/// @brief Sets the active instruction set for the lifetime of the object, then restores the
/// previous one (tests: `simd::ScopedIsa scalar(simd::Isa::Scalar);`).
class ScopedIsa {
public:
    explicit ScopedIsa(Isa isa) : mPrevious(setActive(isa)) {}
    ~ScopedIsa() { setActive(mPrevious); }
    ScopedIsa(const ScopedIsa&) = delete;
    ScopedIsa& operator=(const ScopedIsa&) = delete;

private:
    Isa mPrevious;
};

}  // namespace curvflow::simd
