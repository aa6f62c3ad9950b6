// SPDX-License-Identifier: Apache-2.0
/// @file experiments/common/run.h
/// @brief What every `curvflow` subcommand shares: global options, the run record
/// (manifest.json), terminal progress, and the mapping of errors to exit codes.
#pragma once

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "curvature/util/progress.h"
#include "curvature/util/timer.h"

namespace curvflow::experiments {

/// @brief Process exit codes (STYLE 4.6).
enum ExitCode : int { kExitOk = 0, kExitUsage = 1, kExitFailed = 2 };

/// @brief Options every subcommand accepts (declared once on the top-level app).
struct GlobalOptions {
    int threads = 0;             ///< 0: all cores
    bool quiet = false;          ///< no progress lines
    std::string simd = "auto";   ///< the vector instruction set: scalar, avx2 or auto
    int effectiveThreads() const;

    /// @brief Register --threads, --quiet and --simd on the top-level app.
    void add(CLI::App& app);
    /// @brief After parsing, before any command runs: make --simd, when given, the setting
    /// every kernel obeys (simd::setActive). Not given, the start-up setting stands (the
    /// CPU's best, or scalar under CURVFLOW_SIMD=scalar).
    void apply() const;

private:
    const CLI::Option* mSimdOption = nullptr;
};

/// @brief The record a run leaves beside its output: every parameter value (defaults
/// included), version, threads, the vector instruction set that ran ("simd"), input
/// checksums, wall time per phase, counters, status.
class Manifest {
public:
    /// @param command the subcommand path, e.g. "experiment crease"
    Manifest(std::string command, const GlobalOptions& global);

    /// @brief Record every option of `app` (given or default) under "parameters".
    void recordOptions(const CLI::App& app);
    void setParameter(const std::string& key, nlohmann::json value);
    /// @brief Record an input file with its SHA-256 and size. @throw IoError
    void addInput(const std::filesystem::path& path, const std::string& role);
    void addOutput(const std::filesystem::path& path);
    /// @brief Accumulate wall time for a named phase.
    void addPhaseSeconds(const std::string& phase, double seconds);
    /// @brief Time `f()` as phase `phase`, returning its result.
    template <class F>
    decltype(auto) phase(const std::string& name, F&& f) {
        WallTimer t;
        struct Guard {
            Manifest* m; const std::string& n; WallTimer& t;
            ~Guard() { m->addPhaseSeconds(n, t.seconds()); }
        } guard{this, name, t};
        return f();
    }
    nlohmann::json& results() { return mJson["results"]; }
    void setStatus(const std::string& status, const std::string& reason = {});
    const nlohmann::json& json() const { return mJson; }

    /// @brief Write `dir/manifest.json` atomically (adds end time and total wall time).
    /// @throw IoError
    void write(const std::filesystem::path& dir);
    /// @brief The same, to `dir/name` (e.g. one manifest per image in a shared folder).
    void write(const std::filesystem::path& dir, const std::string& name);

private:
    nlohmann::json mJson;
    WallTimer mTotal;
};

/// @brief Progress on stderr: a live line redrawn in place when stderr is a terminal;
/// silent otherwise or when quiet. Thread-safe.
class TerminalProgress : public Progress {
public:
    explicit TerminalProgress(bool quiet);
    ~TerminalProgress() override;
    void begin(std::string_view task, std::int64_t totalWork) override;
    void advance(std::int64_t work = 1) override;
    void status(std::string_view text) override;
    void end() override;
    bool enabled() const { return mEnabled; }

private:
    void draw(bool force);
    bool mEnabled;
    std::mutex mMutex;
    std::string mTask, mStatus;
    std::int64_t mTotal = 0, mDone = 0;
    WallTimer mTimer;
    double mLastDraw = -1.0;
};

/// @brief Create `dir` (and parents). @throw IoError with the reason
void makeOutputDir(const std::filesystem::path& dir);

/// @brief Wall-clock ISO-8601 UTC timestamp.
std::string isoTimestamp();

/// @brief Version line: "curvflow 0.1.0 (git abcdef, Release, GNU 12.2.0)".
std::string versionString();

/// @brief A subcommand registers its options on `app` and returns the body to run once
/// parsing succeeded. Bodies return an exit code; errors they throw become one line on
/// stderr and kExitFailed (ConfigError: kExitUsage).
using CommandBody = std::function<int()>;
struct Command {
    CLI::App* app = nullptr;
    CommandBody body;
};

}  // namespace curvflow::experiments
