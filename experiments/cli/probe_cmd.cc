// SPDX-License-Identifier: Apache-2.0
// PLACEHOLDER: replaced by the issue that builds `curvflow probe`.
#include "curvature/util/error.h"
#include "experiments/cli/commands.h"

namespace curvflow::experiments {

Command addProbeCommand(CLI::App& parent, const GlobalOptions& /*global*/) {
    CLI::App* app = parent.add_subcommand("probe", "(not built yet)");
    return {app, [] () -> int { throw ConfigError("curvflow probe is not built yet"); }};
}

}  // namespace curvflow::experiments
