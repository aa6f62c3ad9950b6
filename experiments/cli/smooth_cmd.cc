// SPDX-License-Identifier: Apache-2.0
// PLACEHOLDER: replaced by the issue that builds `curvflow smooth`.
#include "curvature/util/error.h"
#include "experiments/cli/commands.h"

namespace curvflow::experiments {

Command addSmoothCommand(CLI::App& parent, const GlobalOptions& /*global*/) {
    CLI::App* app = parent.add_subcommand("smooth", "(not built yet)");
    return {app, [] () -> int { throw ConfigError("curvflow smooth is not built yet"); }};
}

}  // namespace curvflow::experiments
