// SPDX-License-Identifier: Apache-2.0
#include "experiments/cli/group_cmd.h"

namespace curvflow::experiments {

Command addBenchCommand(CLI::App& parent, const GlobalOptions& global) {
    CLI::App* app = parent.add_subcommand(
        "bench", "benchmarks against the named anchors (Teem, ITK, OpenVDB), in one run");
    return makeGroup(app, {addBenchProbeCommand(*app, global), addBenchRenderCommand(*app, global),
                           addBenchSmoothCommand(*app, global)});
}

}  // namespace curvflow::experiments
