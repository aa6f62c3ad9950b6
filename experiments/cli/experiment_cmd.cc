// SPDX-License-Identifier: Apache-2.0
// PLACEHOLDER: replaced by the issue that builds `curvflow experiment`.
#include "curvature/util/error.h"
#include "experiments/cli/commands.h"

namespace curvflow::experiments {

Command addExperimentCommand(CLI::App& parent, const GlobalOptions& /*global*/) {
    CLI::App* app = parent.add_subcommand("experiment", "(not built yet)");
    return {app, [] () -> int { throw ConfigError("curvflow experiment is not built yet"); }};
}

}  // namespace curvflow::experiments
