// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/smooth_cmd.cc
/// @brief `curvflow smooth`: evolve a level set by one of the curvature flows and record
/// every iteration: DIR/stats.csv (one row per iteration, row 0 = the input), DIR/final.vdb
/// and DIR/snapshots/NNNN.vdb (grid "surface"), DIR/manifest.json. A run that diverges or
/// collapses still writes all of these, with the status and reason, and exits 2.
#include <openvdb/io/File.h>
#include <openvdb/tools/GridTransformer.h>
#include <openvdb/tools/LevelSetUtil.h>

#include <cmath>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "experiments/cli/commands.h"
#include "experiments/common/inputs.h"
#include "levelset/evolver.h"
#include "levelset/scenes.h"

namespace curvflow::experiments {

namespace fs = std::filesystem;

namespace {

struct SmoothOptions {
    std::string scene;
    std::string input;
    std::string grid;
    double iso = std::nan("");
    std::string inside = "higher";
    int voxels = 128;
    std::string method = "iso";
    double conductance = levelset::EvolverParams{}.conductance;
    int iterations = 0;
    double time = 0.0;
    double dtFactor = levelset::EvolverParams{}.dtFactor;
    int saveEvery = 0;
    int normalIterations = levelset::EvolverParams{}.normalIterations;
    int regularizationIterations = levelset::EvolverParams{}.regularizationIterations;
    int refitIterations = levelset::EvolverParams{}.refitIterations;
    int renormIterations = levelset::EvolverParams{}.renormIterations;
    int renormEvery = levelset::EvolverParams{}.renormEvery;
    int normalEvery = 0;  // not given: the method's default (levelset::defaultNormalEvery)
    std::string renormScheme = "method";  // the method's default (levelset::defaultRenormScheme)
    int bandWidth = 0;
    double rmsTolerance = 0.0;
    double energyGrowth = levelset::StopRules{}.energyGrowthTolerance;
    double volumeLoss = levelset::StopRules{}.volumeLossTolerance;
    std::string out;
};

void writeVdb(const fs::path& path, const openvdb::FloatGrid& grid,
              const levelset::StepStats& s, const std::string& method) {
    // A new grid (own name and metadata) sharing the tree, which writing does not modify.
    auto copy = openvdb::gridPtrCast<openvdb::FloatGrid>(grid.copyGridWithNewTree());
    copy->setTree(std::const_pointer_cast<openvdb::FloatTree>(grid.constTreePtr()));
    copy->setName("surface");
    copy->insertMeta("curvflow_method", openvdb::StringMetadata(method));
    copy->insertMeta("curvflow_iteration", openvdb::Int32Metadata(s.iteration));
    copy->insertMeta("curvflow_time", openvdb::DoubleMetadata(s.time));
    writeAtomically(path, [&](const fs::path& tmp) {
        openvdb::io::File file(tmp.string());
        file.write({copy});
        file.close();
    });
}

std::string csvHeader() {
    return "iteration,time,dt,rms_change_voxels,max_change_voxels,area,volume,energy,"
           "mean_kappa,band_voxels,interface_voxels,seconds,renorm_seconds,finite\n";
}

std::string csvRow(const levelset::StepStats& s) {
    std::ostringstream o;
    o << std::setprecision(10) << s.iteration << ',' << s.time << ',' << s.dt << ','
      << s.rmsChangeVoxels << ',' << s.maxChangeVoxels << ',' << s.area << ',' << s.volume << ','
      << s.energy << ',' << s.meanKappa << ',' << s.bandVoxels << ',' << s.interfaceVoxels << ','
      << s.seconds << ',' << s.renormSeconds << ',' << (s.finite ? 1 : 0) << '\n';
    return o.str();
}

std::string snapshotName(int iteration) {
    std::ostringstream s;
    s << std::setw(4) << std::setfill('0') << iteration << ".vdb";
    return s.str();
}

int runSmooth(const SmoothOptions& o, const CLI::App& app, const GlobalOptions& global) {
    CF_CHECK(ConfigError, o.scene.empty() != o.input.empty(),
             "give exactly one of --scene NAME[,key=value...] and --input FILE");
    CF_CHECK(ConfigError, (o.iterations > 0) != (o.time > 0.0),
             "give exactly one of --iterations N and --time T");
    CF_CHECK(ConfigError, o.saveEvery >= 0, "--save-every must be >= 0");
    CF_CHECK(ConfigError, o.inside == "higher" || o.inside == "lower", "--inside '", o.inside,
             "': expected lower or higher");
    std::optional<levelset::RenormScheme> renormScheme;  // unset: the method's default
    if (o.renormScheme != "method") renormScheme = levelset::parseRenormScheme(o.renormScheme);
    Manifest manifest("smooth", global);
    manifest.recordOptions(app);

    // ---- input ----
    const std::string source = o.scene.empty() ? o.input : "scene:" + o.scene;
    LoadedInput in = manifest.phase("load", [&] { return loadInput(source, o.grid, o.voxels); });
    if (!in.file.empty()) manifest.addInput(in.file, "input");
    manifest.setParameter("input_description", in.description);
    openvdb::FloatGrid::Ptr phi =
        manifest.phase("to-level-set", [&] { return levelSetOf(in, o.iso, o.inside); });

    levelset::EvolverParams params;
    params.conductance = o.conductance;
    params.dtFactor = o.dtFactor;
    params.normalIterations = o.normalIterations;
    params.regularizationIterations = o.regularizationIterations;
    params.refitIterations = o.refitIterations;
    params.renormIterations = o.renormIterations;
    params.renormEvery = o.renormEvery;
    if (app.get_option("--normal-every")->count() > 0) params.normalEvery = o.normalEvery;
    params.renormScheme = renormScheme;
    params.halfWidthVoxels = o.bandWidth;
    params.threaded = global.effectiveThreads() > 1;
    auto evolver = manifest.phase("setup", [&] { return levelset::makeEvolver(o.method, phi, params); });
    // the values that ran, also where the method chose them
    const levelset::EvolverParams& ran = evolver->params();
    manifest.setParameter("renorm-scheme", levelset::renormSchemeName(*ran.renormScheme));
    manifest.setParameter("normal-every", std::to_string(*ran.normalEvery));
    manifest.setParameter("dt", evolver->dt());
    manifest.setParameter("stable_dt", evolver->stableDt());
    manifest.setParameter("band_half_width_voxels", evolver->halfWidthVoxels());
    manifest.setParameter("voxel_size", evolver->grid().voxelSize()[0]);

    levelset::StopRules rules;
    rules.maxIterations = o.iterations;
    rules.maxTime = o.time;
    rules.rmsToleranceVoxels = o.rmsTolerance;
    rules.energyGrowthTolerance = o.energyGrowth;
    rules.volumeLossTolerance = o.volumeLoss;

    const fs::path outDir = o.out, snapDir = outDir / "snapshots";
    makeOutputDir(o.saveEvery > 0 ? snapDir : outDir);
    std::string csv = csvHeader();
    TerminalProgress progress(global.quiet);
    double writeSeconds = 0.0;
    const levelset::SnapshotHook hook = [&](const openvdb::FloatGrid& grid,
                                            const levelset::StepStats& s) {
        WallTimer t;
        csv += csvRow(s);
        writeFileAtomically(outDir / "stats.csv", csv);
        if (o.saveEvery > 0 && s.iteration % o.saveEvery == 0) {
            writeVdb(snapDir / snapshotName(s.iteration), grid, s, o.method);
            manifest.addOutput(snapDir / snapshotName(s.iteration));
        }
        writeSeconds += t.seconds();
        return true;
    };
    const levelset::RunResult result = levelset::run(*evolver, rules, hook, &progress);
    manifest.addPhaseSeconds("evolve", result.seconds);
    manifest.addPhaseSeconds("write", writeSeconds);
    manifest.phase("write", [&] {
        writeVdb(outDir / "final.vdb", evolver->grid(), result.last, o.method);
    });

    auto& res = manifest.results();
    res["status"] = levelset::runStatusName(result.status);
    res["reason"] = result.reason;
    res["iterations"] = result.iterations;
    res["time"] = result.last.time;
    res["energy_initial"] = result.initial.energy;
    res["energy_final"] = result.last.energy;
    res["volume_initial"] = result.initial.volume;
    res["volume_final"] = result.last.volume;
    res["area_initial"] = result.initial.area;
    res["area_final"] = result.last.area;
    res["seconds_per_iteration"] =
        result.iterations > 0 ? result.seconds / result.iterations : 0.0;
    manifest.setStatus(levelset::runStatusName(result.status), result.reason);
    manifest.addOutput(outDir / "stats.csv");
    manifest.addOutput(outDir / "final.vdb");
    manifest.write(outDir);
    if (!global.quiet) {
        std::cout << std::setprecision(4) << "smooth " << o.method << ": "
                  << levelset::runStatusName(result.status) << " (" << result.reason << "), "
                  << result.iterations << " iterations, time " << result.last.time
                  << ", energy " << result.initial.energy << " -> " << result.last.energy
                  << ", " << 1e3 * (result.iterations ? result.seconds / result.iterations : 0.0)
                  << " ms/iteration\n  " << (outDir / "final.vdb").string() << "\n";
    }
    return result.status == levelset::RunStatus::Ok ? kExitOk : kExitFailed;
}

}  // namespace

Command addSmoothCommand(CLI::App& parent, const GlobalOptions& global) {
    auto o = std::make_shared<SmoothOptions>();
    CLI::App* app = parent.add_subcommand(
        "smooth", "evolve a level set by a curvature flow (mcf, iso, aniso, fourth) and record "
                  "every iteration");
    app->option_defaults()->always_capture_default();
    app->add_option("--scene", o->scene,
                    "procedural scene NAME[,voxels=N,noise=A,seed=S,band=W] (sphere, torus, csg)");
    app->add_option("--input", o->input, "a .vdb level set, a mesh (.obj/.ply/.off) or a scalar "
                                         "volume (.nrrd/.nhdr, with --iso)");
    app->add_option("--grid", o->grid, "grid name in a .vdb (default: the first float grid)");
    app->add_option("--iso", o->iso, "isovalue of a scalar-volume input");
    app->add_option("--inside", o->inside, "scalar volumes: lower|higher values inside (CT: higher)");
    app->add_option("--voxels", o->voxels, "meshes: voxels across the longest side");
    app->add_option("--method", o->method, "mcf, iso, aniso or fourth")
        ->check(CLI::IsMember(levelset::methodNames()));
    app->add_option("--conductance", o->conductance,
                    "aniso: edge-stopping conductance mu (normal variation per voxel)");
    app->add_option("--iterations", o->iterations, "stop after N iterations");
    app->add_option("--time", o->time, "stop at simulated time T (world units^2)");
    app->add_option("--dt-factor", o->dtFactor, "time step as a fraction of the stability bound");
    app->add_option("--save-every", o->saveEvery, "write snapshots/NNNN.vdb every K iterations (0: none)");
    app->add_option("--normal-iterations", o->normalIterations, "iso/aniso: normal diffusion sub-steps");
    app->add_option("--regularization-iterations", o->regularizationIterations,
                    "aniso: isotropic sub-steps before measuring the conductance");
    app->add_option("--refit-iterations", o->refitIterations, "iso/aniso: refit sub-steps");
    app->add_option("--renorm-iterations", o->renormIterations,
                    "Eikonal renormalisation iterations per step (LevelSetTracker)");
    app->add_option("--renorm-every", o->renormEvery,
                    "iso/aniso: renormalise after every K-th iteration (and when the interface "
                    "nears the band's edge)");
    app->add_option("--normal-every", o->normalEvery,
                    "iso/aniso: process the normals every K-th iteration and only refit phi to "
                    "them in between (ITK's schedule; 1: every iteration); default (method): "
                    "4 for iso, 1 otherwise")
        ->default_str("method");
    app->add_option("--renorm-scheme", o->renormScheme,
                    "upwind scheme of the renormalisation: hjweno5, second (cheaper, more "
                    "dissipative) or first; default (method): second for iso (lower error "
                    "there), hjweno5 otherwise");
    app->add_option("--band-width", o->bandWidth, "band half-width in voxels (0: derived)");
    app->add_option("--rms-tol", o->rmsTolerance, "stop when the RMS change falls below (voxels)");
    app->add_option("--energy-growth", o->energyGrowth,
                    "diverged when energy exceeds (1 + this) x its minimum so far");
    app->add_option("--volume-loss", o->volumeLoss,
                    "collapsed when the volume changes by more than this fraction");
    app->add_option("--out", o->out, "output folder")->required();
    return {app, [o, app, &global]() { return runSmooth(*o, *app, global); }};
}

}  // namespace curvflow::experiments
