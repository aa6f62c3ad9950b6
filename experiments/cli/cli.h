// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/cli.h
/// @brief The whole `curvflow` command line: the top-level app, its global options and every
/// subcommand, built once; main() runs it and tests inspect it (the options each command
/// declares, their groups and descriptions).
#pragma once

#include <CLI/CLI.hpp>

#include <vector>

#include "experiments/cli/commands.h"

namespace curvflow::experiments {

class CommandLine {
public:
    /// @brief Registers the global options and every subcommand.
    CommandLine();
    CommandLine(const CommandLine&) = delete;  // the commands hold references to mGlobal
    CommandLine& operator=(const CommandLine&) = delete;

    /// @brief Parse, apply the global options (threads, --simd) and run the chosen command.
    /// @return the exit code: --help/--version 0, a usage error 1 (one line on stderr), else
    /// the command's (an error it throws: one line, ConfigError 1, others 2)
    int run(int argc, char** argv);

    CLI::App& app() { return mApp; }
    const GlobalOptions& global() const { return mGlobal; }

private:
    CLI::App mApp;
    GlobalOptions mGlobal;
    std::vector<Command> mCommands;
};

}  // namespace curvflow::experiments
