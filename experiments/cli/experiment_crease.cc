// SPDX-License-Identifier: Apache-2.0
// PLACEHOLDER: replaced by the issue that builds it.
#include "curvature/util/error.h"
#include "experiments/cli/commands.h"

namespace curvflow::experiments {

Command addCreaseExperiment(CLI::App& parent, const GlobalOptions& /*global*/) {
    CLI::App* app = parent.add_subcommand("crease", "(not built yet)");
    return {app, []() -> int { throw ConfigError("crease is not built yet"); }};
}

}  // namespace curvflow::experiments
