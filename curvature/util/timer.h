// SPDX-License-Identifier: Apache-2.0
/// @file curvature/util/timer.h
/// @brief Wall-clock timer in seconds (steady clock).
#pragma once

#include <chrono>

namespace curvflow {

class WallTimer {
public:
    WallTimer() : mStart(Clock::now()) {}
    void restart() { mStart = Clock::now(); }
    /// @return seconds since construction or the last restart()
    double seconds() const {
        return std::chrono::duration<double>(Clock::now() - mStart).count();
    }

private:
    using Clock = std::chrono::steady_clock;
    Clock::time_point mStart;
};

}  // namespace curvflow
