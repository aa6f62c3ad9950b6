// SPDX-License-Identifier: Apache-2.0
#include "experiments/cli/cli.h"

#include <openvdb/openvdb.h>
#include <tbb/global_control.h>

#include <iostream>

#include "curvature/util/error.h"

namespace curvflow::experiments {

CommandLine::CommandLine()
    : mApp("curvflow: curvature-driven level-set smoothing with a curvature raycaster\n"
           "(Kindlmann, Whitaker, Tasdizen & Moller 2003)",
           "curvflow") {
    mApp.option_defaults()->always_capture_default();
    mApp.require_subcommand(1);
    mGlobal.add(mApp);
    mApp.set_version_flag("--version", versionString());
    mApp.fallthrough();
    mCommands = {addProbeCommand(mApp, mGlobal), addRenderCommand(mApp, mGlobal),
                 addSmoothCommand(mApp, mGlobal), addExperimentCommand(mApp, mGlobal),
                 addBenchCommand(mApp, mGlobal)};
}

int CommandLine::run(int argc, char** argv) {
    try {
        mApp.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        // --help and --version are "successes"; every real parse error is one line, exit 1
        if (e.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) return mApp.exit(e);
        std::cerr << "curvflow: error: " << e.what() << " [see --help]\n";
        return kExitUsage;
    }

    try {
        mGlobal.apply();
        openvdb::initialize();
        tbb::global_control threads(tbb::global_control::max_allowed_parallelism,
                                    static_cast<std::size_t>(mGlobal.effectiveThreads()));
        for (const Command& c : mCommands) {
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

}  // namespace curvflow::experiments
