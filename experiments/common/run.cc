// SPDX-License-Identifier: Apache-2.0
#include "experiments/common/run.h"

#include <unistd.h>

#include <cstdio>
#include <ctime>
#include <thread>

#include <Eigen/Core>
#include <openvdb/version.h>
#include <tbb/version.h>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "curvature/util/simd.h"
#include "curvflow_git_revision.h"
#include "curvflow_version.h"

namespace fs = std::filesystem;

namespace curvflow::experiments {

int GlobalOptions::effectiveThreads() const {
    if (threads > 0) return threads;
    const unsigned n = std::thread::hardware_concurrency();
    return n == 0 ? 1 : static_cast<int>(n);
}

void GlobalOptions::add(CLI::App& app) {
    app.add_option("--threads", threads, "worker threads (0: all cores)")
        ->check(CLI::NonNegativeNumber)
        ->capture_default_str();
    app.add_flag("--quiet,-q", quiet, "no progress lines on stderr");
    mSimdOption = app.add_option("--simd", simd,
                                 "vector instructions every kernel uses: scalar, avx2, or auto "
                                 "(the best this CPU has; avx2 where the CPU lacks it runs "
                                 "scalar). Not given: auto, or scalar where the environment "
                                 "sets CURVFLOW_SIMD=scalar. manifest.json records the one "
                                 "that ran (docs/cli.md)")
                      ->check(CLI::IsMember({"scalar", "avx2", "auto"}))
                      ->capture_default_str();
}

void GlobalOptions::apply() const {
    if (mSimdOption && mSimdOption->count() > 0) simd::setActive(simd::parse(simd, "--simd"));
}

std::string versionString() {
    return detail::concat("curvflow ", CURVFLOW_VERSION, " (git ", CURVFLOW_GIT_REVISION, ", ",
                          CURVFLOW_BUILD_TYPE, ", ", CURVFLOW_COMPILER, ")");
}

std::string isoTimestamp() {
    const std::time_t now = std::time(nullptr);
    std::tm tm{};
    gmtime_r(&now, &tm);
    char buf[32];
    std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
    return buf;
}

void makeOutputDir(const fs::path& dir) {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec || !fs::is_directory(dir)) {
        throw IoError(detail::concat(dir.string(), ": cannot create output folder (",
                                     ec ? ec.message() : "not a folder", ")"));
    }
}

// ---- Manifest ----

Manifest::Manifest(std::string command, const GlobalOptions& global) {
    mJson["command"] = std::move(command);
    mJson["version"] = {{"curvflow", CURVFLOW_VERSION},
                        {"git", CURVFLOW_GIT_REVISION},
                        {"build_type", CURVFLOW_BUILD_TYPE},
                        {"compiler", CURVFLOW_COMPILER},
                        {"openvdb", OPENVDB_LIBRARY_VERSION_STRING},
                        {"eigen", detail::concat(EIGEN_WORLD_VERSION, ".", EIGEN_MAJOR_VERSION,
                                                 ".", EIGEN_MINOR_VERSION)},
                        {"tbb", detail::concat(TBB_VERSION_MAJOR, ".", TBB_VERSION_MINOR)}};
    mJson["threads"] = global.effectiveThreads();
    mJson["simd"] = simd::name(simd::active());
    mJson["started"] = isoTimestamp();
    char host[256] = {};
    ::gethostname(host, sizeof host - 1);
    mJson["host"] = host;
    mJson["parameters"] = nlohmann::json::object();
    mJson["inputs"] = nlohmann::json::array();
    mJson["outputs"] = nlohmann::json::array();
    mJson["phases_seconds"] = nlohmann::json::object();
    mJson["results"] = nlohmann::json::object();
    mJson["status"] = "running";
}

void Manifest::recordOptions(const CLI::App& app) {
    for (const CLI::Option* opt : app.get_options()) {
        const std::string name = opt->get_single_name();
        if (name.empty() || name == "help" || name == "help-all") continue;
        nlohmann::json value;
        if (opt->count() > 0) {
            const auto& res = opt->results();
            if (opt->get_expected_max() == 0) {
                value = true;  // a flag that was given
            } else if (res.size() == 1) {
                value = res.front();
            } else {
                value = res;
            }
        } else if (opt->get_expected_max() == 0) {
            value = false;
        } else {
            value = opt->get_default_str();
        }
        mJson["parameters"][name] = value;
    }
}

void Manifest::setParameter(const std::string& key, nlohmann::json value) {
    mJson["parameters"][key] = std::move(value);
}

void Manifest::addInput(const fs::path& path, const std::string& role) {
    std::error_code ec;
    const auto size = fs::file_size(path, ec);
    mJson["inputs"].push_back({{"role", role},
                               {"path", path.string()},
                               {"bytes", ec ? 0 : size},
                               {"sha256", sha256File(path)}});
}

void Manifest::addOutput(const fs::path& path) { mJson["outputs"].push_back(path.string()); }

void Manifest::addPhaseSeconds(const std::string& phase, double seconds) {
    auto& p = mJson["phases_seconds"];
    p[phase] = (p.contains(phase) ? p[phase].get<double>() : 0.0) + seconds;
}

void Manifest::setStatus(const std::string& status, const std::string& reason) {
    mJson["status"] = status;
    if (!reason.empty()) mJson["status_reason"] = reason;
}

void Manifest::write(const fs::path& dir) { write(dir, "manifest.json"); }

void Manifest::write(const fs::path& dir, const std::string& name) {
    mJson["finished"] = isoTimestamp();
    mJson["wall_seconds"] = mTotal.seconds();
    writeFileAtomically(dir / name, mJson.dump(2) + "\n");
}

// ---- TerminalProgress ----

TerminalProgress::TerminalProgress(bool quiet) : mEnabled(!quiet && ::isatty(STDERR_FILENO)) {}

TerminalProgress::~TerminalProgress() {
    if (mEnabled && !mTask.empty()) end();
}

void TerminalProgress::begin(std::string_view task, std::int64_t totalWork) {
    std::lock_guard<std::mutex> lock(mMutex);
    mTask = std::string(task);
    mStatus.clear();
    mTotal = totalWork;
    mDone = 0;
    mTimer.restart();
    mLastDraw = -1.0;
    draw(true);
}

void TerminalProgress::advance(std::int64_t work) {
    std::lock_guard<std::mutex> lock(mMutex);
    mDone += work;
    draw(false);
}

void TerminalProgress::status(std::string_view text) {
    std::lock_guard<std::mutex> lock(mMutex);
    mStatus = std::string(text);
    draw(false);
}

void TerminalProgress::end() {
    std::lock_guard<std::mutex> lock(mMutex);
    if (mEnabled && !mTask.empty()) {
        draw(true);
        std::fputc('\n', stderr);
        std::fflush(stderr);
    }
    mTask.clear();
}

void TerminalProgress::draw(bool force) {
    if (!mEnabled) return;
    const double now = mTimer.seconds();
    if (!force && now - mLastDraw < 0.1 && mDone != mTotal) return;
    mLastDraw = now;
    char eta[32] = "";
    if (mTotal > 0 && mDone > 0 && mDone < mTotal) {
        std::snprintf(eta, sizeof eta, ", eta %.0fs", now / mDone * (mTotal - mDone));
    }
    if (mTotal > 0) {
        std::fprintf(stderr, "\r\033[K%s %lld/%lld (%.1fs%s) %s", mTask.c_str(),
                     static_cast<long long>(mDone), static_cast<long long>(mTotal), now, eta,
                     mStatus.c_str());
    } else {
        std::fprintf(stderr, "\r\033[K%s %lld (%.1fs) %s", mTask.c_str(),
                     static_cast<long long>(mDone), now, mStatus.c_str());
    }
    std::fflush(stderr);
}

}  // namespace curvflow::experiments
