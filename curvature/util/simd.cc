// SPDX-License-Identifier: Apache-2.0
#include "curvature/util/simd.h"

#include <atomic>
#include <cstdlib>

#include "curvature/util/error.h"

namespace curvflow::simd {

namespace {

Isa detect() {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
    __builtin_cpu_init();
    if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return Isa::Avx2;
#endif
    return Isa::Scalar;
}

/// The start-up setting: cpuBest(), or what CURVFLOW_SIMD says (an unknown value is ignored:
/// an environment variable cannot be reported as a command-line error this early).
Isa initial() {
    const char* env = std::getenv("CURVFLOW_SIMD");
    if (env && std::string(env) == "scalar") return Isa::Scalar;
    return cpuBest();
}

std::atomic<Isa>& current() {
    static std::atomic<Isa> isa{initial()};
    return isa;
}

}  // namespace

Isa cpuBest() {
    static const Isa best = detect();
    return best;
}

Isa active() { return current().load(std::memory_order_relaxed); }

Isa setActive(Isa isa) {
    const Isa clamped = static_cast<int>(isa) <= static_cast<int>(cpuBest()) ? isa : cpuBest();
    return current().exchange(clamped, std::memory_order_relaxed);
}

const char* name(Isa isa) { return isa == Isa::Avx2 ? "avx2" : "scalar"; }

Isa parse(const std::string& text, const char* what) {
    if (text == "scalar") return Isa::Scalar;
    if (text == "avx2") return Isa::Avx2;
    if (text == "auto") return cpuBest();
    CF_CHECK(ConfigError, false, what, " '", text, "': expected scalar, avx2 or auto");
    return Isa::Scalar;
}

}  // namespace curvflow::simd
