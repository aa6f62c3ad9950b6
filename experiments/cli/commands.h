// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/commands.h
/// @brief The subcommands of `curvflow`. Each registers its options on a CLI11 subcommand and
/// returns the body main() runs when that subcommand was chosen.
#pragma once

#include "experiments/common/run.h"

namespace curvflow::experiments {

Command addProbeCommand(CLI::App& parent, const GlobalOptions& global);       // probe_cmd.cc
Command addRenderCommand(CLI::App& parent, const GlobalOptions& global);      // render_cmd.cc
Command addSmoothCommand(CLI::App& parent, const GlobalOptions& global);      // smooth_cmd.cc
Command addExperimentCommand(CLI::App& parent, const GlobalOptions& global);  // experiment_cmd.cc
Command addBenchCommand(CLI::App& parent, const GlobalOptions& global);       // bench_cmd.cc

}  // namespace curvflow::experiments
