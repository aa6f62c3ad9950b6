// SPDX-License-Identifier: Apache-2.0
// PLACEHOLDER: replaced by the issue that builds `curvflow bench`.
#include "curvature/util/error.h"
#include "experiments/cli/commands.h"

namespace curvflow::experiments {

Command addBenchCommand(CLI::App& parent, const GlobalOptions& /*global*/) {
    CLI::App* app = parent.add_subcommand("bench", "(not built yet)");
    return {app, [] () -> int { throw ConfigError("curvflow bench is not built yet"); }};
}

}  // namespace curvflow::experiments
