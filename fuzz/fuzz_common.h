// SPDX-License-Identifier: Apache-2.0
/// @file fuzz/fuzz_common.h
/// @brief Shared by the libFuzzer targets: the readers take paths, so each input is written
/// to a per-process temporary file first. The contract every target checks: a reader either
/// succeeds or throws a curvflow::Error (ConfigError / IoError); any other exception, crash,
/// sanitizer report or leak is a bug.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <string>

#include "curvature/util/error.h"

namespace curvflow::fuzz {

/// A file named `fuzz-<pid><suffix>` in a private temporary folder, rewritten per input.
inline std::filesystem::path writeInput(const std::uint8_t* data, std::size_t size,
                                        const std::string& suffix) {
    static const std::filesystem::path dir = [] {
        auto d = std::filesystem::temp_directory_path() /
                 ("curvflow-fuzz-" + std::to_string(::getpid()));
        std::filesystem::create_directories(d);
        return d;
    }();
    const std::filesystem::path p = dir / ("input" + suffix);
    std::ofstream out(p, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
    return p;
}

/// Run `f`; typed curvflow errors are the expected outcome for bad bytes, anything else aborts.
template <class F>
void expectOnlyTypedErrors(F&& f) {
    try {
        f();
    } catch (const curvflow::Error&) {
    } catch (const std::exception& e) {
        std::fprintf(stderr, "untyped exception: %s\n", e.what());
        std::abort();
    }
}

}  // namespace curvflow::fuzz
