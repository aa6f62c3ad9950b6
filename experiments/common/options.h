// SPDX-License-Identifier: Apache-2.0
/// @file experiments/common/options.h
/// @brief Small pieces the experiment drivers share: parsing of "WxH" and "x,y,z" options, a
/// camera framing a grid, and running the plotting script and other programs.
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>
#include <filesystem>
#include <string>

#include "render/camera.h"

namespace curvflow::experiments {

/// @brief "WxH" with 1 <= W, H <= 16384. @throw ConfigError naming the option
Eigen::Vector2i parseSize(const std::string& s, const char* option = "--size");
/// @brief "x,y,z" (finite). @throw ConfigError naming the option
Eigen::Vector3d parseVec3(const std::string& s, const char* option);

/// @brief A 30-degree perspective camera looking at the centre of the grid's active bounding
/// box from direction `dir`, far enough for the whole box to fit the frame.
render::Camera autoCamera(const openvdb::FloatGrid& grid, const Eigen::Vector3d& dir,
                          const Eigen::Vector3d& up, const Eigen::Vector2i& size);

/// @brief Single-quote `s` for /bin/sh.
std::string shellQuote(const std::string& s);
/// @brief Run a shell command with its output discarded; true when it exited 0.
bool runQuiet(const std::string& command);
/// @brief `scripts/plot KIND CSV OUTDIR` (matplotlib); false (and no chart) when python3 or
/// matplotlib is missing or the script failed.
bool runPlot(const std::string& kind, const std::filesystem::path& csv,
             const std::filesystem::path& outDir);
/// @brief The source tree this binary was built from (for scripts/ and .cache/).
std::filesystem::path sourceDir();

}  // namespace curvflow::experiments
