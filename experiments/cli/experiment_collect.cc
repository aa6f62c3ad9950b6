// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/experiment_collect.cc
/// @brief `curvflow experiment collect SHARD_DIR... --out DIR`: merge the shard folders of one
/// sweep into the result a single run gives (experiments/common/sweep.h).
#include <memory>

#include "experiments/cli/commands.h"
#include "experiments/common/option_groups.h"
#include "experiments/common/sweep.h"

namespace curvflow::experiments {

Command addCollectExperiment(CLI::App& experiment, const GlobalOptions& global) {
    struct Options {
        std::vector<std::string> shards;
        OutputOptions output;
    };
    auto o = std::make_shared<Options>();
    CLI::App* app = experiment.add_subcommand(
        "collect", "merge the shard folders of a sweep (--task-index/--task-count runs) into one "
                   "result in --out; lists missing or failed tasks and exits 2");
    app->add_option("shards", o->shards, "shard output folders (each has sweep.json)")
        ->required();
    o->output.add(*app, OutputOptions::Spec().outRequired());
    return {app, [o, &global]() {
                std::vector<std::filesystem::path> dirs(o->shards.begin(), o->shards.end());
                return collectSweep(dirs, o->output.path(), global);
            }};
}

}  // namespace curvflow::experiments
