// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/bench_smooth.h
/// @brief The pieces of `curvflow bench smooth` (bench_smooth.cc) that its ITK race
/// (bench_smooth_itk.cc) shares: a result row, an error-against-time curve, and the race's
/// ITK runs and equal-error comparisons.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <limits>
#include <map>
#include <string>
#include <vector>

namespace curvflow::experiments::bench_smooth {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// @brief One row of results.csv: a run of ours, OpenVDB's or ITK's on one scene.
struct Row {
    std::string scene, method;
    int iterations = 0;
    double time = 0, msPerIteration = 0, updatesPerSecond = 0, rmsErrorVoxels = 0;
    double renormFraction = 0;
    double energy = kNaN;            ///< total-curvature energy after the run (ours)
    int renormEvery = 0;             ///< ours: EvolverParams::renormEvery; 0: not ours
    int renormalisations = 0;        ///< ours: iterations that renormalised
    std::size_t bandVoxels = 0;
    std::string status;
    std::string pairedWith;          ///< ITK rows: our method they are compared with
    double itkOverOursMs = kNaN;     ///< ITK rows: ITK ms/iteration over ours (paired)
};

/// @brief Error (voxels) and cumulative stepping time (ms) after each iteration; index 0 =
/// the input.
struct Curve {
    std::vector<double> err, ms;
};

/// @brief A number for a CSV cell; empty when not finite.
std::string num(double v);

/// @brief One ITK filter run on one scene, measured after iterations 1..n and a few more up
/// to m.
struct ItkRun {
    bool ok = false;
    std::string reason;            ///< why not ok
    nlohmann::json info;           ///< curvflow-itk-smooth's JSON line
    std::string command;
    std::filesystem::path json;    ///< where its JSON line was written
    std::map<int, double> errAt;   ///< iteration -> RMS error (voxels); 0 = the input
    double dx = 0;

    double cumulativeMs(int k) const;
    double timeWorld(int k) const;   ///< the sum of ITK's dt (voxel^2), in world units^2
    double activeSum(int k) const;
};

/// @brief Run curvflow-itk-smooth `exe` with `filter` (iso, aniso) for `m` iterations on
/// `sceneSpec` written as a dense NRRD into `dir`, and measure its state after iterations
/// 1..n and a few more up to m with the shapeError() our rows use.
ItkRun runItk(const std::filesystem::path& exe, const std::string& sceneSpec,
              const std::string& filter, int n, int m, double conductance, int threads,
              const std::filesystem::path& dir);

/// @brief ITK's row after `k` iterations, paired with our row `ours`.
Row itkRow(const ItkRun& r, const std::string& sceneSpec, const std::string& filter, int k,
           const Row& ours);

/// @brief The equal-error comparison of one ITK run with our run of the same scene and kind.
struct EqualError {
    std::string scene, itkMethod, ourMethod;
    int iterations = 0;                   ///< ours, and ITK's equal-iteration point
    double ourErr = 0, itkErr = 0, ourMs = 0, itkMs = 0;
    int itkItersToOurErr = -1;            ///< -1: not reached within its run
    double itkMsToOurErr = kNaN;
    int ourItersToItkErr = -1;            ///< -1: not reached within our n iterations
    double ourMsToItkErr = kNaN;
    int itkRunIterations = 0;
};

EqualError equalError(const std::string& scene, const std::string& filter, const Row& ours,
                      const Curve& curve, const ItkRun& r);

/// @brief itk.csv: one row per equal-error comparison.
std::string equalErrorCsv(const std::vector<EqualError>& rows);

/// @brief The comparisons as manifest entries.
nlohmann::json equalErrorJson(const std::vector<EqualError>& rows);

/// @brief `given` (which must exist), else curvflow-itk-smooth next to this program
/// (/proc/self/exe); empty when absent. @throw ConfigError
std::filesystem::path findItk(const std::string& given);

}  // namespace curvflow::experiments::bench_smooth
