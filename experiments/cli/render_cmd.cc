// SPDX-License-Identifier: Apache-2.0
// PLACEHOLDER: replaced by the issue that builds `curvflow render`.
#include "curvature/util/error.h"
#include "experiments/cli/commands.h"

namespace curvflow::experiments {

Command addRenderCommand(CLI::App& parent, const GlobalOptions& /*global*/) {
    CLI::App* app = parent.add_subcommand("render", "(not built yet)");
    return {app, [] () -> int { throw ConfigError("curvflow render is not built yet"); }};
}

}  // namespace curvflow::experiments
