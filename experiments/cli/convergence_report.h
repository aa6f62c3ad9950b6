// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/convergence_report.h
/// @brief What the curvature part of `curvflow experiment convergence`
/// (experiment_convergence.cc) shares with its finisher (convergence_report.cc): the table,
/// the measures compared, the shapes the report names, and the finisher itself.
#pragma once

#include <filesystem>
#include <sstream>
#include <vector>

#include "curvature/measure.h"
#include "experiments/common/run.h"

namespace curvflow::experiments::convergence {

/// @brief The curvature part's table: curvature.csv.
inline constexpr const char* kTable = "curvature";

/// @brief The shapes' sizes (world units): the SDF sphere's radius, the SDF torus's radii.
inline constexpr double kSphereRadius = 0.5;
inline constexpr double kTorusMajor = 0.6, kTorusMinor = 0.25;

/// @brief The measures compared, in CSV order.
inline const std::vector<curvature::Measure>& comparedMeasures() {
    using curvature::Measure;
    static const std::vector<Measure> m = {Measure::K1, Measure::K2, Measure::Mean, Measure::Gauss,
                                           Measure::Flowline};
    return m;
}

/// @brief From curvature.csv in `dir` (nothing when it is absent or empty): orders.csv (the
/// observed order of every successive pair of spacings beside the order the kernels
/// promise), the charts, and the curvature part of the report appended to `report`.
void finishCurvature(const std::filesystem::path& dir, Manifest& manifest,
                     std::ostringstream& report);

}  // namespace curvflow::experiments::convergence
