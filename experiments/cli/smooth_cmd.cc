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
#include "experiments/common/option_groups.h"
#include "levelset/evolver.h"
#include "levelset/scenes.h"

namespace curvflow::experiments {

namespace fs = std::filesystem;

namespace {

struct SmoothOptions {
    InputOptions input;
    EvolverOptions evolver;
    OutputOptions output;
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

/// Options that only make sense together, checked before anything is loaded.
void checkOptions(const SmoothOptions& o) {
    CF_CHECK(ConfigError, o.input.scene.empty() != o.input.input.empty(),
             "give exactly one of --scene NAME[,key=value...] and --input FILE");
    CF_CHECK(ConfigError, (o.evolver.iterations > 0) != (o.evolver.time > 0.0),
             "give exactly one of --iterations N and --time T");
    CF_CHECK(ConfigError, o.output.saveEvery >= 0, "--save-every must be >= 0");
    CF_CHECK(ConfigError, o.input.inside == "higher" || o.input.inside == "lower", "--inside '",
             o.input.inside, "': expected lower or higher");
}

/// The evolver on the input's level set, with the values that ran recorded (also those the
/// method chose: its renormalisation scheme and normal cadence).
std::unique_ptr<levelset::Evolver> buildEvolver(const SmoothOptions& o,
                                                const levelset::EvolverParams& params,
                                                Manifest& manifest) {
    const LoadedInput in = o.input.load(manifest, "input");
    openvdb::FloatGrid::Ptr phi = o.input.levelSet(in, manifest);
    auto evolver = manifest.phase(
        "setup", [&] { return levelset::makeEvolver(o.evolver.method, phi, params); });
    const levelset::EvolverParams& ran = evolver->params();
    manifest.setParameter("renorm-scheme", levelset::renormSchemeName(*ran.renormScheme));
    manifest.setParameter("normal-every", std::to_string(*ran.normalEvery));
    manifest.setParameter("dt", evolver->dt());
    manifest.setParameter("stable_dt", evolver->stableDt());
    manifest.setParameter("band_half_width_voxels", evolver->halfWidthVoxels());
    manifest.setParameter("voxel_size", evolver->grid().voxelSize()[0]);
    return evolver;
}

/// Evolve, writing stats.csv after every iteration and a snapshot every --save-every.
levelset::RunResult evolve(const SmoothOptions& o, levelset::Evolver& evolver,
                           Manifest& manifest, const GlobalOptions& global) {
    const fs::path outDir = o.output.path(), snapDir = outDir / "snapshots";
    makeOutputDir(o.output.saveEvery > 0 ? snapDir : outDir);
    std::string csv = csvHeader();
    TerminalProgress progress(global.quiet);
    double writeSeconds = 0.0;
    const levelset::SnapshotHook hook = [&](const openvdb::FloatGrid& grid,
                                            const levelset::StepStats& s) {
        WallTimer t;
        csv += csvRow(s);
        writeFileAtomically(outDir / "stats.csv", csv);
        if (o.output.saveEvery > 0 && s.iteration % o.output.saveEvery == 0) {
            writeVdb(snapDir / snapshotName(s.iteration), grid, s, o.evolver.method);
            manifest.addOutput(snapDir / snapshotName(s.iteration));
        }
        writeSeconds += t.seconds();
        return true;
    };
    const levelset::RunResult result =
        levelset::run(evolver, o.evolver.stopRules(), hook, &progress);
    manifest.addPhaseSeconds("evolve", result.seconds);
    manifest.addPhaseSeconds("write", writeSeconds);
    return result;
}

/// final.vdb, the results in manifest.json, and the summary line on stdout.
void writeResults(const SmoothOptions& o, const levelset::Evolver& evolver,
                  const levelset::RunResult& result, Manifest& manifest,
                  const GlobalOptions& global) {
    const fs::path outDir = o.output.path();
    manifest.phase("write", [&] {
        writeVdb(outDir / "final.vdb", evolver.grid(), result.last, o.evolver.method);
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
        std::cout << std::setprecision(4) << "smooth " << o.evolver.method << ": "
                  << levelset::runStatusName(result.status) << " (" << result.reason << "), "
                  << result.iterations << " iterations, time " << result.last.time
                  << ", energy " << result.initial.energy << " -> " << result.last.energy
                  << ", " << 1e3 * (result.iterations ? result.seconds / result.iterations : 0.0)
                  << " ms/iteration\n  " << (outDir / "final.vdb").string() << "\n";
    }
}

int runSmooth(const SmoothOptions& o, const CLI::App& app, const GlobalOptions& global) {
    checkOptions(o);
    const levelset::EvolverParams params = o.evolver.params(global.effectiveThreads() > 1);
    Manifest manifest("smooth", global);
    manifest.recordOptions(app);
    std::unique_ptr<levelset::Evolver> evolver = buildEvolver(o, params, manifest);
    const levelset::RunResult result = evolve(o, *evolver, manifest, global);
    writeResults(o, *evolver, result, manifest, global);
    return result.status == levelset::RunStatus::Ok ? kExitOk : kExitFailed;
}

}  // namespace

Command addSmoothCommand(CLI::App& parent, const GlobalOptions& global) {
    auto o = std::make_shared<SmoothOptions>();
    CLI::App* app = parent.add_subcommand(
        "smooth", "evolve a level set by a curvature flow (mcf, iso, aniso, fourth) and record "
                  "every iteration in --out: stats.csv, final.vdb, snapshots/, manifest.json");
    app->option_defaults()->always_capture_default();
    o->input.add(*app, InputOptions::Spec().scene().iso(std::nan("")).inside("higher").voxels(128));
    o->evolver.add(*app, EvolverOptions::Spec()
                             .method("iso")
                             .checkMethod()
                             .iterations(0)
                             .flowParameters()
                             .stopRules());
    o->output.add(*app, OutputOptions::Spec().outRequired().saveEvery(0));
    return {app, [o, app, &global]() { return runSmooth(*o, *app, global); }};
}

}  // namespace curvflow::experiments
