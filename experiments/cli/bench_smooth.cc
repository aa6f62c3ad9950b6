// SPDX-License-Identifier: Apache-2.0
// PLACEHOLDER: replaced by the issue that builds it.
#include "curvature/util/error.h"
#include "experiments/cli/commands.h"

namespace curvflow::experiments {

Command addBenchSmoothCommand(CLI::App& parent, const GlobalOptions& /*global*/) {
    CLI::App* app = parent.add_subcommand("smooth", "(not built yet)");
    return {app, []() -> int { throw ConfigError("smooth is not built yet"); }};
}

}  // namespace curvflow::experiments
