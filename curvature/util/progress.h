// SPDX-License-Identifier: Apache-2.0
/// @file curvature/util/progress.h
/// @brief Host-supplied progress reporting and cancellation (STYLE 4.8).
///
/// Long-running library functions take a `Progress*` last (nullptr: silent). They call
/// advance() once per tile, leaf range or iteration, never per sample or voxel.
#pragma once

#include <cstdint>
#include <string_view>

namespace curvflow {

/// @brief Progress and cancellation; every method is thread-safe in implementations, the
/// defaults do nothing.
class Progress {
public:
    virtual ~Progress() = default;
    virtual void begin(std::string_view /*task*/, std::int64_t /*totalWork*/) {}
    virtual void advance(std::int64_t /*work*/ = 1) {}
    /// @brief Free text shown beside the counter (e.g. "energy 1.2e3").
    virtual void status(std::string_view /*text*/) {}
    virtual bool cancelled() const { return false; }
    virtual void end() {}
};

}  // namespace curvflow
