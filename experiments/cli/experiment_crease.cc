// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/experiment_crease.cc
/// @brief `curvflow experiment crease`: the crease network of a level set as it is smoothed
/// (paper Sec. 6, Fig. 10). Every iteration of the evolver goes through the snapshot hook
/// into the raycaster with one fixed camera and transfer function, and its crease network is
/// measured; the run leaves frames, a montage, a movie (with ffmpeg), stats.csv, charts, a
/// report and manifest.json.
#include <openvdb/tools/GridTransformer.h>
#include <openvdb/tools/LevelSetUtil.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "curvature/measure.h"
#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "experiments/cli/commands.h"
#include "experiments/common/crease_network.h"
#include "experiments/common/inputs.h"
#include "experiments/common/montage.h"
#include "experiments/common/options.h"
#include "levelset/evolver.h"
#include "levelset/scenes.h"
#include "render/image_io.h"
#include "render/render.h"

namespace curvflow::experiments {

namespace fs = std::filesystem;

namespace {

struct CreaseOptions {
    std::string input = "scene:csg,voxels=48,noise=0.3,seed=7";
    std::string grid;
    double iso = std::nan("");
    std::string inside = "higher";
    int voxels = 96;
    std::string method = "aniso";
    int iterations = 40;
    double conductance = levelset::EvolverParams{}.conductance;
    double dtFactor = levelset::EvolverParams{}.dtFactor;
    std::string size = "256x256";
    double thresholdPerVoxel = 0.25;
    int minComponentVoxels = 8;
    double colorMaxPerVoxel = 0.5;
    std::string filters = "bspline3";
    std::string shading = "gooch";
    std::string view = "0.9,-1.4,1.0";
    std::string out = "out/crease";
    bool noMovie = false;
};

std::string frameName(int iteration, const char* ext) {
    std::ostringstream s;
    s << std::setw(4) << std::setfill('0') << iteration << ext;
    return s.str();
}

struct Row {
    levelset::StepStats step;
    CreaseNetwork network;
    double renderSeconds = 0, measureSeconds = 0;
};

std::string csvText(const std::vector<Row>& rows) {
    std::ostringstream o;
    o << std::setprecision(10);
    o << "iteration,time,dt,rms_change_voxels,max_change_voxels,area,volume,energy,"
         "mean_kappa,band_voxels,interface_voxels,evolve_seconds,renorm_seconds,"
         "render_seconds,measure_seconds,crease_area_fraction,crease_components,"
         "crease_voxels,max_total_per_voxel\n";
    for (const Row& r : rows) {
        const auto& s = r.step;
        o << s.iteration << ',' << s.time << ',' << s.dt << ',' << s.rmsChangeVoxels << ','
          << s.maxChangeVoxels << ',' << s.area << ',' << s.volume << ',' << s.energy << ','
          << s.meanKappa << ',' << s.bandVoxels << ',' << s.interfaceVoxels << ',' << s.seconds
          << ',' << s.renormSeconds << ',' << r.renderSeconds << ',' << r.measureSeconds << ','
          << r.network.areaFraction << ',' << r.network.components << ','
          << r.network.creaseVoxels << ',' << r.network.maxTotalPerVoxel << '\n';
    }
    return o.str();
}

int runCrease(const CreaseOptions& o, const CLI::App& app, const GlobalOptions& global) {
    Manifest manifest("experiment crease", global);
    manifest.recordOptions(app);
    const Eigen::Vector2i size = parseSize(o.size);
    const Eigen::Vector3d viewDir = parseVec3(o.view, "--view");
    const render::Shading shading = render::parseShading(o.shading);
    CF_CHECK(ConfigError, o.iterations >= 1 && o.iterations <= 100000, "--iterations ",
             o.iterations, ": expected 1..100000");
    CF_CHECK(ConfigError, o.thresholdPerVoxel > 0 && o.colorMaxPerVoxel > 0,
             "--threshold and --color-max must be positive");

    // ---- input ----
    LoadedInput in = manifest.phase("load", [&] { return loadInput(o.input, o.grid, o.voxels); });
    if (!in.file.empty()) manifest.addInput(in.file, "input");
    manifest.setParameter("input_description", in.description);
    openvdb::FloatGrid::Ptr phi =
        manifest.phase("to-level-set", [&] { return levelSetOf(in, o.iso, o.inside); });
    CF_CHECK(ConfigError, phi->hasUniformVoxels(), o.input,
             ": the level set has non-cubic voxels; resample it first");
    const double dx = phi->voxelSize()[0];

    levelset::EvolverParams params;
    params.conductance = o.conductance;
    params.dtFactor = o.dtFactor;
    std::unique_ptr<levelset::Evolver> evolver = levelset::makeEvolver(o.method, phi, params);

    // ---- fixed rendering parameters for the whole run ----
    render::RenderSettings rs;
    rs.camera = autoCamera(evolver->grid(), viewDir, Eigen::Vector3d(0, 0, 1), size);
    rs.mode = render::Mode::Surface;
    rs.iso = 0.0;
    rs.filters = curvature::FilterSet::fromSpec(o.filters);
    rs.inside = curvature::Inside::Lower;
    rs.transfer = render::TransferFunction::colorBy(curvature::Measure::Total, 0.0,
                                                     o.colorMaxPerVoxel / dx, "sequential");
    rs.shading = shading;
    rs.aovs = {"depth", "k1", "k2", "mean", "gauss", "total"};
    rs.threads = global.effectiveThreads();

    const fs::path outDir = o.out, framesDir = outDir / "frames";
    makeOutputDir(framesDir);
    CreaseNetworkOptions netOpt;
    netOpt.thresholdPerVoxel = o.thresholdPerVoxel;
    CF_CHECK(ConfigError, o.minComponentVoxels >= 1, "--min-component must be >= 1");
    netOpt.minComponentVoxels = static_cast<std::size_t>(o.minComponentVoxels);
    netOpt.filters = o.filters;

    std::vector<Row> rows;
    std::vector<int> connectivityChanges;
    TerminalProgress progress(global.quiet);
    progress.begin("crease " + o.method, o.iterations + 1);
    levelset::StopRules rules;
    rules.maxIterations = o.iterations;

    const levelset::SnapshotHook hook = [&](const openvdb::FloatGrid& grid,
                                            const levelset::StepStats& st) {
        Row row;
        row.step = st;
        WallTimer tr;
        render::RenderStats stats;
        const render::Image img = render::render(grid, rs, &stats);
        const std::string exrName = frameName(st.iteration, ".exr");
        render::writeExr(framesDir / exrName, img, render::renderMetadata(grid, rs, &stats));
        render::writePng(framesDir / frameName(st.iteration, ".png"), img);
        row.renderSeconds = tr.seconds();
        WallTimer tm;
        row.network = measureCreaseNetwork(grid, netOpt);
        row.measureSeconds = tm.seconds();
        if (!rows.empty() && rows.back().network.components != row.network.components)
            connectivityChanges.push_back(st.iteration);
        rows.push_back(row);
        writeFileAtomically(outDir / "stats.csv", csvText(rows));
        std::ostringstream status;
        status << "energy " << std::setprecision(4) << st.energy << ", creases "
               << row.network.components;
        progress.status(status.str());
        progress.advance();
        return true;
    };
    const levelset::RunResult result = levelset::run(*evolver, rules, hook);
    progress.end();
    double evolveSeconds = 0, renderSeconds = 0, measureSeconds = 0;
    for (const Row& r : rows) {
        evolveSeconds += r.step.seconds;
        renderSeconds += r.renderSeconds;
        measureSeconds += r.measureSeconds;
    }
    manifest.addPhaseSeconds("evolve", evolveSeconds);
    manifest.addPhaseSeconds("render", renderSeconds);
    manifest.addPhaseSeconds("crease-network", measureSeconds);

    // ---- montage of six snapshots (Fig. 10) ----
    const int n = static_cast<int>(rows.size());
    std::vector<render::Image> picks;
    std::vector<std::string> labels;
    std::vector<int> pickIterations;
    for (int k = 0; k < std::min(6, n); ++k) {
        const int idx = (n <= 6) ? k : static_cast<int>(std::lround(k * (n - 1) / 5.0));
        pickIterations.push_back(rows[idx].step.iteration);
    }
    manifest.phase("montage", [&] {
        for (int it : pickIterations) {
            picks.push_back(render::readExr(framesDir / frameName(it, ".exr")));
            labels.push_back(std::to_string(it));
        }
        render::writePng(outDir / "montage.png", montage(picks, 3, labels), std::nullopt);
    });

    // ---- movie (optional) and charts ----
    std::string movie;
    if (!o.noMovie && runQuiet("command -v ffmpeg")) {
        manifest.phase("movie", [&] {
            const fs::path tmp = outDir / ".movie.tmp.mp4";
            const std::string cmd = "ffmpeg -y -loglevel error -framerate 10 -i " +
                                    shellQuote((framesDir / "%04d.png").string()) +
                                    " -pix_fmt yuv420p -vf " + shellQuote("pad=ceil(iw/2)*2:ceil(ih/2)*2") + " " +
                                    shellQuote(tmp.string());
            if (runQuiet(cmd)) {
                fs::rename(tmp, outDir / "movie.mp4");
                movie = (outDir / "movie.mp4").string();
            } else {
                fs::remove(tmp);
            }
        });
    }
    const bool charts =
        manifest.phase("charts", [&] { return runPlot("crease", outDir / "stats.csv", outDir); });

    // ---- report ----
    const Row& last = rows.back();
    const double perIterEvolve = rows.size() > 1 ? evolveSeconds / (rows.size() - 1) : 0.0;
    const double perIterRender = renderSeconds / rows.size();
    std::ostringstream rep;
    rep << std::setprecision(4);
    rep << "curvflow experiment crease\n"
        << "  input        " << in.description << "\n"
        << "  method       " << o.method << " (conductance " << o.conductance << ", dt "
        << evolver->dt() << " = " << o.dtFactor << " x stable bound)\n"
        << "  status       " << levelset::runStatusName(result.status) << ": " << result.reason
        << "\n"
        << "  iterations   " << result.iterations << ", simulated time " << last.step.time << "\n"
        << "  energy       " << rows.front().step.energy << " -> " << last.step.energy
        << " (integral of kT^2 dA)\n"
        << "  creases      threshold " << o.thresholdPerVoxel << "/voxel: components "
        << rows.front().network.components << " -> " << last.network.components
        << ", area fraction " << rows.front().network.areaFraction << " -> "
        << last.network.areaFraction << "\n"
        << "  connectivity changes at iterations";
    if (connectivityChanges.empty()) rep << " (none)";
    for (int it : connectivityChanges) rep << ' ' << it;
    rep << "\n"
        << "  time/iter    evolve " << perIterEvolve << " s, render " << perIterRender
        << " s, crease measure " << measureSeconds / rows.size() << " s\n"
        << "  frames       " << (framesDir / "NNNN.exr").string() << " and .png (" << rows.size()
        << " each)\n"
        << "  montage      " << (outDir / "montage.png").string() << " (iterations";
    for (int it : pickIterations) rep << ' ' << it;
    rep << ")\n"
        << "  movie        " << (movie.empty() ? std::string("(ffmpeg not installed)") : movie)
        << "\n"
        << "  stats        " << (outDir / "stats.csv").string() << "\n"
        << "  charts       "
        << (charts ? (outDir / "crease.png").string() + ", .svg" : std::string("(not made)"))
        << "\n";
    writeFileAtomically(outDir / "report.txt", rep.str());

    auto& res = manifest.results();
    res["status"] = levelset::runStatusName(result.status);
    res["reason"] = result.reason;
    res["iterations"] = result.iterations;
    res["energy_initial"] = rows.front().step.energy;
    res["energy_final"] = last.step.energy;
    res["crease_components_initial"] = rows.front().network.components;
    res["crease_components_final"] = last.network.components;
    res["connectivity_changes"] = connectivityChanges;
    res["seconds_per_iteration_evolve"] = perIterEvolve;
    res["seconds_per_iteration_render"] = perIterRender;
    res["camera"] = rs.camera.describe();
    manifest.setStatus(levelset::runStatusName(result.status), result.reason);
    for (const Row& r : rows) {
        manifest.addOutput(framesDir / frameName(r.step.iteration, ".exr"));
        manifest.addOutput(framesDir / frameName(r.step.iteration, ".png"));
    }
    manifest.addOutput(outDir / "stats.csv");
    manifest.addOutput(outDir / "montage.png");
    manifest.addOutput(outDir / "report.txt");
    if (!movie.empty()) manifest.addOutput(movie);
    if (charts) manifest.addOutput(outDir / "crease.png");
    manifest.write(outDir);
    if (!global.quiet) std::cout << rep.str();
    // a diverged or collapsed run is a result, reported with its own status
    return kExitOk;
}

}  // namespace

Command addCreaseExperiment(CLI::App& experiment, const GlobalOptions& global) {
    auto o = std::make_shared<CreaseOptions>();
    CLI::App* app = experiment.add_subcommand(
        "crease", "crease-network evolution under curvature flow, rendered every iteration (Fig. 10)");
    app->option_defaults()->always_capture_default();
    app->add_option("--input", o->input,
                    "scene:NAME[,key=value] (sphere, torus, csg), a .vdb level set, a mesh "
                    "(.obj/.ply/.off) or a scalar volume (.nrrd, with --iso)");
    app->add_option("--grid", o->grid, "grid name in a .vdb (default: the first float grid)");
    app->add_option("--iso", o->iso, "isovalue of a scalar-volume input");
    app->add_option("--inside", o->inside, "scalar volumes: lower|higher values inside (CT: higher)");
    app->add_option("--voxels", o->voxels, "meshes: voxels across the longest side");
    app->add_option("--method", o->method, "evolver: aniso, iso, mcf, fourth");
    app->add_option("--iterations", o->iterations, "iterations to run (each one is rendered)");
    app->add_option("--conductance", o->conductance, "anisotropic edge-stopping conductance mu");
    app->add_option("--dt-factor", o->dtFactor, "time step as a fraction of the stability bound");
    app->add_option("--size", o->size, "frame size WxH");
    app->add_option("--threshold", o->thresholdPerVoxel,
                    "total-curvature threshold of the crease network, 1/voxel");
    app->add_option("--min-component", o->minComponentVoxels,
                    "crease regions of fewer voxels are not counted");
    app->add_option("--color-max", o->colorMaxPerVoxel,
                    "total curvature (1/voxel) at the top of the colormap");
    app->add_option("--filters", o->filters, "filter set for rendering and measuring");
    app->add_option("--shading", o->shading, "gooch, phong or none");
    app->add_option("--view", o->view, "direction from the object's centre to the eye x,y,z");
    app->add_option("--out", o->out, "output folder");
    app->add_flag("--no-movie", o->noMovie, "do not encode movie.mp4 even when ffmpeg exists");
    return {app, [o, app, &global] { return runCrease(*o, *app, global); }};
}

}  // namespace curvflow::experiments
