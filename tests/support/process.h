// SPDX-License-Identifier: Apache-2.0
/// @file tests/support/process.h
/// @brief Run the built `curvflow` program (or any command) and capture stdout, stderr and
/// the exit code, for end-to-end tests of the command line.
#pragma once

#include <string>

namespace curvflow::test {

struct ProcessResult {
    int exitCode = -1;
    std::string out, err;
};

/// @brief Run `command` through /bin/sh; stdout and stderr captured separately.
ProcessResult runCommand(const std::string& command);

/// @brief Run `<build>/bin/curvflow <args>` (args are passed to the shell as written).
ProcessResult runCurvflow(const std::string& args);

/// @brief Path of the built curvflow binary.
std::string curvflowBinary();

}  // namespace curvflow::test
