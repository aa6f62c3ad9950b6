// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/group_cmd.h
/// @brief A command group (`bench`, `experiment`): one subcommand whose body runs the chosen child.
#pragma once

#include <vector>

#include "experiments/cli/commands.h"

namespace curvflow::experiments {

inline Command makeGroup(CLI::App* app, std::vector<Command> children) {
    app->require_subcommand(1);
    return {app, [children = std::move(children)]() -> int {
                for (const Command& c : children) {
                    if (c.app && c.app->parsed() && c.body) return c.body();
                }
                return kExitUsage;
            }};
}

}  // namespace curvflow::experiments
