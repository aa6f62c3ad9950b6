// SPDX-License-Identifier: Apache-2.0
// PLACEHOLDER: replaced by the issue that builds it.
#include "curvature/util/error.h"
#include "experiments/cli/commands.h"

namespace curvflow::experiments {

Command addUncertaintyExperiment(CLI::App& parent, const GlobalOptions& /*global*/) {
    CLI::App* app = parent.add_subcommand("uncertainty", "(not built yet)");
    return {app, []() -> int { throw ConfigError("uncertainty is not built yet"); }};
}

}  // namespace curvflow::experiments
