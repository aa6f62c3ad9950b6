// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/commands.h
/// @brief The subcommands of `curvflow`. Each registers its options on a CLI11 subcommand and
/// returns the body main() runs when that subcommand was chosen. `bench` and `experiment` are
/// groups: each of their children lives in its own file.
#pragma once

#include "experiments/common/run.h"

namespace curvflow::experiments {

Command addProbeCommand(CLI::App& parent, const GlobalOptions& global);       // probe_cmd.cc
Command addRenderCommand(CLI::App& parent, const GlobalOptions& global);      // render_cmd.cc
Command addSmoothCommand(CLI::App& parent, const GlobalOptions& global);      // smooth_cmd.cc
Command addExperimentCommand(CLI::App& parent, const GlobalOptions& global);  // experiment_cmd.cc
Command addBenchCommand(CLI::App& parent, const GlobalOptions& global);       // bench_cmd.cc

// Children of `curvflow bench` (bench_<name>.cc).
Command addBenchProbeCommand(CLI::App& bench, const GlobalOptions& global);
Command addBenchRenderCommand(CLI::App& bench, const GlobalOptions& global);
Command addBenchSmoothCommand(CLI::App& bench, const GlobalOptions& global);

// Children of `curvflow experiment` (experiment_<name>.cc).
Command addCreaseExperiment(CLI::App& experiment, const GlobalOptions& global);
Command addUncertaintyExperiment(CLI::App& experiment, const GlobalOptions& global);
Command addConvergenceExperiment(CLI::App& experiment, const GlobalOptions& global);
Command addFiltersExperiment(CLI::App& experiment, const GlobalOptions& global);  // experiment_filters.cc
Command addCollectExperiment(CLI::App& experiment, const GlobalOptions& global);  // sweeps

}  // namespace curvflow::experiments
