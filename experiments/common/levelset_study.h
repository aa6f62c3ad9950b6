// SPDX-License-Identifier: Apache-2.0
/// @file experiments/common/levelset_study.h
/// @brief The level-set and stability parts of `curvflow experiment convergence` (issue 7),
/// as a library the command's sweep calls: options, tables, tasks, the task runner and the
/// finisher (charts from the CSV alone, report section, manifest results).
///
/// Parts and tables (all lengths in world units unless a column says voxels; kappa = k1 + k2):
/// - "levelset":
///   - `levelset_mcf.csv`: a radius-1 sphere under mean-curvature flow to the same simulated
///     time T at every resolution (voxels across the sphere's diameter: dx, dx/2, dx/4),
///     against r(T)^2 = 1 - 4T. The radius is measured three ways: from the enclosed volume
///     (r = (3V/4pi)^(1/3)), from the area (r = sqrt(A/4pi)), and as the mean distance of the
///     projected zero crossing from the centre (the primary error, `error_mean`).
///   - `levelset_drift.csv`: isotropic (total-curvature) flow on a CLEAN sphere for N
///     iterations at the same resolutions: signed radius drift in voxels (it should be 0).
///   - `levelset_edges.csv`: anisotropic flow on the noisy csg scene at several conductances
///     mu, with isotropic flow as the mu = infinity reference: RMS distance to the clean shape
///     on the faces (noise left, > 6 voxels from every sharp edge) and near the edges (crease
///     lost, within 2 voxels of an edge), and the mean offset of the zero crossing from the
///     true edge at the scene's crease samples (0 = still sharp).
/// - "stability": every evolver (mcf, iso, aniso, fourth) at dt = factor x stableDt() for a
///   fixed number of iterations on a small noisy sphere: run status (ok / diverged /
///   collapsed) and its reason, energy growth, first failing iteration (`stability.csv`).
///
/// Every row has its wall time per iteration (a timing column), for the speed-against-
/// accuracy companion charts. Tasks are independent and deterministic (threaded runs give
/// bit-identical grids); only the timing columns differ between runs.
#pragma once

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <openvdb/openvdb.h>

#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include "experiments/common/sweep.h"

namespace curvflow::experiments {

/// @brief Options of the level-set and stability parts (prefixed --ls- and --stability-, so
/// they cannot clash with the curvature part's).
struct LevelsetStudyOptions {
    /// Sphere resolutions, voxels across the diameter (each should double the last).
    std::string resolutions = "16,32,64";
    double mcfTime = 0.05;           ///< simulated time T of the MCF runs (world units^2)
    double mcfDtFactor = 0.9;        ///< dt factor of the MCF runs
    int driftIterations = 100;       ///< iterations of isotropic flow on the clean sphere
    std::string conductances = "0.02,0.05,0.1,0.2,0.5,1";  ///< aniso mu values (iso added)
    int edgeVoxels = 48;             ///< csg resolution of the edge-retention runs
    double edgeNoise = 0.5;          ///< csg noise amplitude, voxels
    int edgeSeed = 5;                ///< csg noise seed
    int edgeIterations = 40;         ///< iterations of the edge-retention runs
    std::string stabilityMethods = "mcf,iso,aniso,fourth";
    std::string stabilityFactors = "0.25,0.5,1,1.5,2,3,4,6,8";
    int stabilityIterations = 40;    ///< iterations of each stability run
    std::string stabilityScene = "sphere,voxels=32,noise=0.3,seed=1";
    double stabilityEnergyGrowth = 1.0;  ///< diverged when energy > (1 + this) x its minimum

    /// @brief Register the options above on `app` (with defaults shown).
    void addTo(CLI::App& app);
};

/// @brief The tables the level-set and stability tasks add rows to (levelset_mcf,
/// levelset_drift, levelset_edges, stability).
std::vector<SweepTable> levelsetStudyTables();

/// @brief The tasks of the selected `parts` ("levelset", "stability"), in a fixed order.
/// Every task's params has "kind" ("levelset-mcf", "levelset-drift", "levelset-edges",
/// "stability") and everything the task needs. @throw ConfigError for bad options
std::vector<SweepTask> levelsetStudyTasks(const LevelsetStudyOptions& options,
                                          const std::set<std::string>& parts);

/// @brief True for the tasks levelsetStudyTasks() makes (by their "kind").
bool isLevelsetStudyTask(const SweepTask& task);

/// @brief Run one task of levelsetStudyTasks(): its rows go into `t`'s tables.
/// @throw ConfigError for a task that is not one of ours
void runLevelsetStudyTask(TaskContext& t);

/// @brief Distance (world units) from `p` to the nearest sharp edge of the clean `csg` scene
/// (levelset/scenes.h): its 12 box edges, two convex cap rims and two concave rims. The
/// edge-retention measure splits the surface by it into edge and face zones.
double csgEdgeDistance(const openvdb::Vec3d& p);

/// @brief Charts (scripts/plots/levelset_convergence.py, scripts/plots/stability.py),
/// `levelset_report.md` and manifest results (observed orders, drift, failure factors), made
/// from the CSV files in `dir` alone; tables without rows are skipped.
void finishLevelsetStudy(const std::filesystem::path& dir, const nlohmann::json& parameters,
                         Manifest& manifest);

}  // namespace curvflow::experiments
