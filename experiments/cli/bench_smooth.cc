// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/bench_smooth.cc
/// @brief `curvflow bench smooth`: ms per iteration, band-voxel updates per second and error
/// against the true shape after equal simulated time, for our evolvers and, in the same run,
/// OpenVDB 10's LevelSetFilter::meanCurvature (DESIGN.md anchors). ITK 5.2's fourth-order
/// filters are quoted from DESIGN.md (they are raced only when ITK is installed; it is not a
/// dependency of this build).
#include <openvdb/tools/LevelSetFilter.h>

#include <cmath>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "curvature/util/timer.h"
#include "experiments/cli/commands.h"
#include "levelset/evolver.h"
#include "levelset/scenes.h"

namespace curvflow::experiments {

namespace {

struct BenchOptions {
    int voxels = 64;
    double noise = 0.5;
    int iterations = 20;
    int sphereVoxels = 80;  ///< DESIGN.md anchor: SDF sphere of radius 40 voxels
    std::string out = "out/bench-smooth";
};

struct Row {
    std::string scene, method;
    int iterations = 0;
    double time = 0, msPerIteration = 0, updatesPerSecond = 0, rmsErrorVoxels = 0;
    double renormFraction = 0;
    std::size_t bandVoxels = 0;
    std::string status;
};

Row runOurs(const std::string& sceneSpec, const std::string& method, int iterations,
            double dtFactor, int renorm, bool threaded) {
    levelset::EvolverParams p;
    p.dtFactor = dtFactor;
    p.renormIterations = renorm;
    p.threaded = threaded;
    auto e = levelset::makeEvolver(method, levelset::makeScene(sceneSpec), p);
    levelset::StopRules rules;
    rules.maxIterations = iterations;
    double renormSeconds = 0.0;
    std::size_t updates = 0;
    const levelset::RunResult r =
        levelset::run(*e, rules, [&](const openvdb::FloatGrid&, const levelset::StepStats& s) {
            renormSeconds += s.renormSeconds;
            if (s.iteration > 0) updates += s.bandVoxels;
            return true;
        });
    levelset::SceneSpec truth = levelset::parseSceneSpec(sceneSpec);
    truth.noiseVoxels = 0.0;
    Row row;
    row.scene = sceneSpec;
    row.method = method;
    row.iterations = r.iterations;
    row.time = e->time();
    row.msPerIteration = r.iterations ? 1e3 * r.seconds / r.iterations : 0.0;
    row.updatesPerSecond = r.seconds > 0 ? double(updates) / r.seconds : 0.0;
    row.rmsErrorVoxels = levelset::shapeError(e->grid(), truth).rmsVoxels;
    row.renormFraction = r.seconds > 0 ? renormSeconds / r.seconds : 0.0;
    row.bandVoxels = r.last.bandVoxels;
    row.status = levelset::runStatusName(r.status);
    return row;
}

/// OpenVDB's mean-curvature filter: its own dt = dx^2/3 on (k1+k2)/2, i.e. kappa-flow time
/// dx^2/6 per iteration; tracker defaults (HJWENO5, TVD_RK1, 3 normalisations).
Row runOpenVdb(const std::string& sceneSpec, int iterations) {
    auto grid = levelset::makeScene(sceneSpec);
    openvdb::tools::LevelSetFilter<openvdb::FloatGrid> filter(*grid);
    WallTimer t;
    std::size_t updates = 0;
    for (int i = 0; i < iterations; ++i) {
        updates += grid->activeVoxelCount();
        filter.meanCurvature();
    }
    const double seconds = t.seconds();
    levelset::SceneSpec truth = levelset::parseSceneSpec(sceneSpec);
    truth.noiseVoxels = 0.0;
    const double dx = grid->voxelSize()[0];
    Row row;
    row.scene = sceneSpec;
    row.method = "openvdb-mcf";
    row.iterations = iterations;
    row.time = iterations * dx * dx / 6.0;
    row.msPerIteration = 1e3 * seconds / iterations;
    row.updatesPerSecond = double(updates) / seconds;
    row.rmsErrorVoxels = levelset::shapeError(*grid, truth).rmsVoxels;
    row.bandVoxels = grid->activeVoxelCount();
    row.status = "ok";
    return row;
}

std::string csvText(const std::vector<Row>& rows) {
    std::ostringstream o;
    o << std::setprecision(6)
      << "scene,method,iterations,time,ms_per_iteration,band_voxel_updates_per_second,"
         "rms_error_voxels,renorm_fraction,band_voxels,status\n";
    for (const Row& r : rows) {
        o << '"' << r.scene << "\"," << r.method << ',' << r.iterations << ',' << r.time << ','
          << r.msPerIteration << ',' << r.updatesPerSecond << ',' << r.rmsErrorVoxels << ','
          << r.renormFraction << ',' << r.bandVoxels << ',' << r.status << '\n';
    }
    return o.str();
}

int runBench(const BenchOptions& o, const CLI::App& app, const GlobalOptions& global) {
    CF_CHECK(ConfigError, o.iterations >= 2, "--iterations must be >= 2");
    Manifest manifest("bench smooth", global);
    manifest.recordOptions(app);
    const bool threaded = global.effectiveThreads() > 1;
    const int kRenorm = levelset::EvolverParams{}.renormIterations;  // our default
    std::vector<Row> rows;
    auto show = [&](const Row& r) {
        rows.push_back(r);
        if (!global.quiet) {
            std::cout << std::left << std::setw(34) << r.scene << std::setw(12) << r.method
                      << std::right << std::fixed << std::setprecision(1) << std::setw(9)
                      << r.msPerIteration << " ms/it " << std::setprecision(2) << std::setw(6)
                      << r.updatesPerSecond / 1e6 << " M upd/s  err " << std::setprecision(3)
                      << r.rmsErrorVoxels << " vox  band " << r.bandVoxels << "  renorm "
                      << std::setprecision(0) << 100 * r.renormFraction << "%  " << r.status
                      << "\n";
        }
    };

    // 1. The anchor race: clean sphere of radius sphereVoxels/2, mean-curvature flow,
    //    same motion per iteration (dt = dx^2/6 on kappa).
    const std::string sphere = "sphere,voxels=" + std::to_string(o.sphereVoxels);
    runOurs(sphere, "mcf", 2, 1.0, 3, threaded);  // warm-up (page faults, TBB pool)
    const Row vdb = runOpenVdb(sphere, o.iterations);
    show(vdb);
    const Row ours3 = runOurs(sphere, "mcf", o.iterations, 1.0, 3, threaded);
    show(ours3);
    const Row ours2 = runOurs(sphere, "mcf", o.iterations, 1.0, kRenorm, threaded);
    show(ours2);
    Row oursIso = runOurs(sphere, "iso", o.iterations, 0.9, kRenorm, threaded);
    show(oursIso);

    // 2. Noisy sphere, torus, csg at equal simulated time (all three share dt = 0.9 dx^2/6).
    for (const char* name : {"sphere", "torus", "csg"}) {
        std::ostringstream spec;
        spec << name << ",voxels=" << o.voxels << ",noise=" << o.noise << ",seed=1";
        for (const char* method : {"mcf", "iso", "aniso"}) {
            show(runOurs(spec.str(), method, o.iterations, 0.9, kRenorm, threaded));
        }
        Row v = runOpenVdb(spec.str(), int(std::lround(o.iterations * 0.9)));
        show(v);
    }

    // 3. Cost follows area: doubling the resolution (iso, noisy sphere).
    std::ostringstream lo, hi;
    lo << "sphere,voxels=" << o.voxels / 2 << ",noise=" << o.noise;
    hi << "sphere,voxels=" << o.voxels << ",noise=" << o.noise;
    const Row rLo = runOurs(lo.str(), "iso", o.iterations, 0.9, kRenorm, threaded);
    show(rLo);
    const Row rHi = runOurs(hi.str(), "iso", o.iterations, 0.9, kRenorm, threaded);
    show(rHi);

    // 4. The fourth-order baseline: its step is dx^4/72 (vs dx^2/6).
    std::ostringstream f;
    f << "sphere,voxels=" << o.voxels / 2 << ",noise=" << o.noise;
    show(runOurs(f.str(), "fourth", o.iterations, 0.9, kRenorm, threaded));

    const double ratio2 = ours2.msPerIteration / vdb.msPerIteration;
    const double ratio3 = ours3.msPerIteration / vdb.msPerIteration;
    const double scaling = rHi.msPerIteration / rLo.msPerIteration;
    if (!global.quiet) {
        std::cout << std::setprecision(2) << "\nmcf vs OpenVDB LevelSetFilter::meanCurvature on "
                  << sphere << ": " << ratio3 << "x its time per iteration (3 renormalisations, "
                  << "as OpenVDB), " << ratio2 << "x (" << kRenorm << ", our default); goal <= 1.5x\n"
                  << "iso, doubling the resolution: " << scaling
                  << "x the time per iteration (goal <= 4.5x; surface ~4x, volume 8x)\n"
                  << "ITK 5.2 fourth-order filters (DESIGN.md, not raced here): 68 / 64 ms per "
                  << "iteration on the radius-40 sphere; iso here: " << oursIso.msPerIteration
                  << " ms -> " << 68.0 / oursIso.msPerIteration << "x faster (goal >= 20x)\n";
    }
    makeOutputDir(o.out);
    writeFileAtomically(std::filesystem::path(o.out) / "results.csv", csvText(rows));
    auto& res = manifest.results();
    res["mcf_vs_openvdb_ratio_renorm3"] = ratio3;
    res["mcf_vs_openvdb_ratio_default_renorm"] = ratio2;
    res["iso_resolution_doubling_cost"] = scaling;
    res["iso_ms_per_iteration_radius40"] = oursIso.msPerIteration;
    res["itk_anchor_ms_per_iteration"] = 68.0;
    manifest.addOutput(std::filesystem::path(o.out) / "results.csv");
    manifest.setStatus("ok");
    manifest.write(o.out);
    return kExitOk;
}

}  // namespace

Command addBenchSmoothCommand(CLI::App& parent, const GlobalOptions& global) {
    auto o = std::make_shared<BenchOptions>();
    CLI::App* app = parent.add_subcommand(
        "smooth", "evolvers vs OpenVDB LevelSetFilter::meanCurvature (and the ITK anchors)");
    app->option_defaults()->always_capture_default();
    app->add_option("--voxels", o->voxels, "voxels across the noisy scenes");
    app->add_option("--noise", o->noise, "noise amplitude of the scenes (voxels)");
    app->add_option("--iterations", o->iterations, "iterations per timed run");
    app->add_option("--sphere-voxels", o->sphereVoxels, "voxels across the anchor sphere (80: radius 40)");
    app->add_option("--out", o->out, "output folder (results.csv, manifest.json)");
    return {app, [o, app, &global]() { return runBench(*o, *app, global); }};
}

}  // namespace curvflow::experiments
