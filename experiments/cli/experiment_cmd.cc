// SPDX-License-Identifier: Apache-2.0
#include "experiments/cli/group_cmd.h"

namespace curvflow::experiments {

Command addExperimentCommand(CLI::App& parent, const GlobalOptions& global) {
    CLI::App* app = parent.add_subcommand(
        "experiment", "the paper's experiments (crease evolution, Fig. 10; uncertainty, Fig. 11) and the "
        "studies (sweeps; collect merges their shards)");
    return makeGroup(app, {
                              addCreaseExperiment(*app, global),
                              addUncertaintyExperiment(*app, global),
                              addConvergenceExperiment(*app, global),
                              addFiltersExperiment(*app, global),
                              addCollectExperiment(*app, global),
                          });
}

}  // namespace curvflow::experiments
