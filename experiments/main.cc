// SPDX-License-Identifier: Apache-2.0
/// @file experiments/main.cc
/// @brief `curvflow`: one program, one subcommand per capability. Parses, sets the thread
/// count, runs the chosen body, and turns any error into one line on stderr + an exit code.
#include <openvdb/openvdb.h>
#include <tbb/global_control.h>

#include <cstdio>
#include <iostream>
#if defined(__GLIBC__)
#include <malloc.h>
#endif
#include <memory>
#include <vector>

#include "curvature/util/error.h"
#include "experiments/cli/commands.h"

using namespace curvflow;
using namespace curvflow::experiments;

namespace {
/// Keep freed heap memory for reuse instead of returning it to the kernel at once: the
/// level-set steps allocate and free tracker buffers of a few MB every iteration, and on the
/// VMs we measure on each new 4 KiB page costs ~12 us to fault in (a LevelSetTracker pass on a
/// 100 k-voxel band: 36 -> 30 ms, 3x fewer page faults).
void keepFreedMemory() {
#if defined(__GLIBC__)
    mallopt(M_TRIM_THRESHOLD, 512 << 20);
    mallopt(M_TOP_PAD, 16 << 20);
    mallopt(M_MMAP_THRESHOLD, 64 << 20);
#endif
}
}  // namespace

int main(int argc, char** argv) {
    keepFreedMemory();
    CLI::App app{"curvflow: curvature-driven level-set smoothing with a curvature raycaster\n"
                 "(Kindlmann, Whitaker, Tasdizen & Moller 2003)",
                 "curvflow"};
    app.option_defaults()->always_capture_default();
    app.require_subcommand(1);
    GlobalOptions global;
    app.add_option("--threads", global.threads, "worker threads (0: all cores)")
        ->check(CLI::NonNegativeNumber)
        ->capture_default_str();
    app.add_flag("--quiet,-q", global.quiet, "no progress lines on stderr");
    app.set_version_flag("--version", versionString());
    app.fallthrough();

    std::vector<Command> commands = {
        addProbeCommand(app, global), addRenderCommand(app, global),
        addSmoothCommand(app, global), addExperimentCommand(app, global),
        addBenchCommand(app, global)};

    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        // --help and --version are "successes"; every real parse error is one line, exit 1
        if (e.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) return app.exit(e);
        std::cerr << "curvflow: error: " << e.what() << " [see --help]\n";
        return kExitUsage;
    }

    try {
        openvdb::initialize();
        tbb::global_control threads(tbb::global_control::max_allowed_parallelism,
                                    static_cast<std::size_t>(global.effectiveThreads()));
        for (const Command& c : commands) {
            if (c.app && c.app->parsed() && c.body) return c.body();
        }
        std::cerr << "curvflow: no subcommand chosen (see --help)\n";
        return kExitUsage;
    } catch (const ConfigError& e) {
        std::cerr << "curvflow: error: " << e.what() << "\n";
        return kExitUsage;
    } catch (const std::exception& e) {
        std::cerr << "curvflow: error: " << e.what() << "\n";
        return kExitFailed;
    }
}
