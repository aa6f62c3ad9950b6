// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/experiment_crease.cc
/// @brief `curvflow experiment crease`: the crease network of a level set as it is smoothed
/// (paper Sec. 6, Fig. 10). Every iteration of the evolver goes through the snapshot hook
/// into the raycaster with one fixed camera and transfer function, and its crease network is
/// measured; the run leaves frames, a montage, a movie (with ffmpeg), stats.csv, charts, a
/// report and manifest.json.
#include <openvdb/tools/GridTransformer.h>
#include <openvdb/tools/LevelSetUtil.h>

#include <atomic>
#include <csignal>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <set>
#include <sstream>

#include "curvature/measure.h"
#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "experiments/cli/commands.h"
#include "experiments/common/crease_network.h"
#include "experiments/common/inputs.h"
#include "experiments/common/montage.h"
#include "experiments/common/options.h"
#include "experiments/common/sweep.h"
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
    int saveEvery = 10;
    bool resume = false;
};

// Ctrl-C / kill -TERM: finish the iteration being written, save a snapshot, stop.
std::atomic<int> gStopSignal{0};
extern "C" void onStopSignal(int sig) { gStopSignal.store(sig); }

/// Options that may differ between a run and its resumption (they do not change any output
/// of the iterations already done).
const std::set<std::string> kResumableChanges = {"iterations", "resume", "no-movie"};

/// Snapshot metadata: the exact evolver and run state after an iteration.
constexpr const char* kMetaIteration = "curvflow_iteration";
constexpr const char* kMetaTime = "curvflow_time";
constexpr const char* kMetaMinEnergy = "curvflow_min_energy";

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

/// Rows of a stats.csv written by csvText, read back (for --resume). Values were written with
/// 10 significant digits and are written again the same way, so the file does not change.
std::vector<Row> rowsFromCsv(const fs::path& file) {
    const CsvTable t = readCsv(file);
    std::vector<Row> rows;
    for (std::size_t r = 0; r < t.rows.size(); ++r) {
        Row row;
        auto& s = row.step;
        s.iteration = static_cast<int>(t.number(r, "iteration"));
        s.time = t.number(r, "time");
        s.dt = t.number(r, "dt");
        s.rmsChangeVoxels = t.number(r, "rms_change_voxels");
        s.maxChangeVoxels = t.number(r, "max_change_voxels");
        s.area = t.number(r, "area");
        s.volume = t.number(r, "volume");
        s.energy = t.number(r, "energy");
        s.meanKappa = t.number(r, "mean_kappa");
        s.bandVoxels = static_cast<std::size_t>(t.number(r, "band_voxels"));
        s.interfaceVoxels = static_cast<std::size_t>(t.number(r, "interface_voxels"));
        s.seconds = t.number(r, "evolve_seconds");
        s.renormSeconds = t.number(r, "renorm_seconds");
        row.renderSeconds = t.number(r, "render_seconds");
        row.measureSeconds = t.number(r, "measure_seconds");
        row.network.areaFraction = t.number(r, "crease_area_fraction");
        row.network.components = static_cast<int>(t.number(r, "crease_components"));
        row.network.creaseVoxels = static_cast<std::size_t>(t.number(r, "crease_voxels"));
        row.network.maxTotalPerVoxel = t.number(r, "max_total_per_voxel");
        CF_CHECK(IoError, s.iteration == static_cast<int>(r), file.string(), ": row ", r + 1,
                 " is iteration ", s.iteration, ", expected ", r);
        rows.push_back(row);
    }
    return rows;
}

/// The latest snapshot at or before `maxIteration` in `dir` ("NNNN.vdb") whose iteration is a
/// multiple of `multipleOf`; -1 when none. A run resumes from one where the evolver processes
/// its normals (EvolverParams::normalEvery), so that it repeats the uninterrupted run.
int latestSnapshot(const fs::path& dir, int maxIteration, int multipleOf) {
    int best = -1;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(dir, ec)) {
        const std::string name = e.path().filename().string();
        if (name.size() != 8 || name.substr(4) != ".vdb") continue;
        const std::string digits = name.substr(0, 4);
        if (digits.find_first_not_of("0123456789") != std::string::npos) continue;
        const int it = std::stoi(digits);
        if (it <= maxIteration && it % multipleOf == 0) best = std::max(best, it);
    }
    return best;
}

/// Remove frames/snapshots of iterations after `keep` (left by an interrupted run).
void removeAfter(const fs::path& dir, int keep) {
    std::error_code ec;
    std::vector<fs::path> drop;
    for (const auto& e : fs::directory_iterator(dir, ec)) {
        const std::string name = e.path().filename().string();
        if (name.size() < 5 || name.substr(0, 4).find_first_not_of("0123456789") != std::string::npos)
            continue;
        if (std::stoi(name.substr(0, 4)) > keep) drop.push_back(e.path());
    }
    for (const auto& p : drop) fs::remove(p, ec);
}

void writeSnapshot(const fs::path& file, const openvdb::FloatGrid& grid, int iteration,
                   double time, double minEnergy) {
    openvdb::FloatGrid::Ptr copy = grid.deepCopy();
    copy->setName("surface");
    copy->insertMeta(kMetaIteration, openvdb::Int32Metadata(iteration));
    copy->insertMeta(kMetaTime, openvdb::DoubleMetadata(time));
    copy->insertMeta(kMetaMinEnergy, openvdb::DoubleMetadata(minEnergy));
    writeAtomically(file, [&](const fs::path& tmp) {
        openvdb::io::File f(tmp.string());
        f.write({copy});
        f.close();
    });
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
    CF_CHECK(ConfigError, o.saveEvery >= 0, "--save-every must be >= 0");
    const int normalEvery = *evolver->params().normalEvery;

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

    const fs::path outDir = o.out, framesDir = outDir / "frames",
                   snapshotsDir = outDir / "snapshots";

    // ---- resume: the rows, frames and snapshot of an earlier, interrupted run ----
    std::vector<Row> rows;
    std::unique_ptr<levelset::RunReference> reference;
    if (o.resume) {
        const fs::path previous = outDir / "manifest.json";
        std::ifstream in(previous);
        CF_CHECK(IoError, in, previous.string(),
                 ": no earlier run to resume (run without --resume first)");
        nlohmann::json before;
        try {
            in >> before;
        } catch (const std::exception& e) {
            throw IoError(detail::concat(previous.string(), ": not valid JSON (", e.what(), ")"));
        }
        const nlohmann::json& now = manifest.json()["parameters"];
        for (const auto& [key, value] : now.items()) {
            if (kResumableChanges.count(key) || key == "input_description") continue;
            CF_CHECK(ConfigError, before["parameters"].contains(key) && before["parameters"][key] == value,
                     "--resume: --", key, " ", value.dump(), " differs from the earlier run's ",
                     before["parameters"].value(key, nlohmann::json()).dump(), " in ",
                     previous.string());
        }
        rows = rowsFromCsv(outDir / "stats.csv");
        CF_CHECK(IoError, !rows.empty(), (outDir / "stats.csv").string(), ": no rows to resume from");
        const int k = latestSnapshot(snapshotsDir, rows.back().step.iteration, normalEvery);
        CF_CHECK(IoError, k >= 0, snapshotsDir.string(), ": no snapshot to resume from (the run ",
                 "saves one every --save-every iterations; ", o.method, " resumes at a multiple of ",
                 normalEvery, ", where it processes its normals)");
        CF_CHECK(ConfigError, k < o.iterations, "--resume: the run already has ", k,
                 " iterations; give --iterations above ", k, " to continue it");
        openvdb::io::File f((snapshotsDir / frameName(k, ".vdb")).string());
        openvdb::FloatGrid::Ptr snap;
        double time = 0, minEnergy = 0;
        try {
            f.open();
            snap = openvdb::gridPtrCast<openvdb::FloatGrid>(f.readGrid("surface"));
            f.close();
            CF_CHECK(IoError, snap, "not a float grid");
            time = snap->metaValue<double>(kMetaTime);
            minEnergy = snap->metaValue<double>(kMetaMinEnergy);
            CF_CHECK(IoError, snap->metaValue<int32_t>(kMetaIteration) == k, "iteration mismatch");
        } catch (const std::exception& e) {
            throw IoError(detail::concat((snapshotsDir / frameName(k, ".vdb")).string(),
                                         ": cannot resume from this snapshot (", e.what(), ")"));
        }
        rows.resize(static_cast<std::size_t>(k) + 1);
        removeAfter(framesDir, k);
        removeAfter(snapshotsDir, k);
        // a killed run can leave a half-written frame or snapshot under its temporary name
        for (const fs::path& d : {outDir, framesDir, snapshotsDir}) removeStaleTemporaries(d);
        writeFileAtomically(outDir / "stats.csv", csvText(rows));
        // the camera above was framed on the input, exactly as in the first run
        evolver = levelset::makeEvolver(o.method, snap, params);
        evolver->resumeAt(k, time);
        reference = std::make_unique<levelset::RunReference>();
        reference->initial = rows.front().step;
        reference->minEnergy = minEnergy;
        manifest.setParameter("resumed_from_iteration", k);
    }
    makeOutputDir(framesDir);
    if (o.saveEvery > 0) makeOutputDir(snapshotsDir);
    if (!o.resume) {
        // a run that is killed leaves this record (status "running") for --resume
        manifest.setStatus("running");
        manifest.write(outDir);
    }
    CreaseNetworkOptions netOpt;
    netOpt.thresholdPerVoxel = o.thresholdPerVoxel;
    CF_CHECK(ConfigError, o.minComponentVoxels >= 1, "--min-component must be >= 1");
    netOpt.minComponentVoxels = static_cast<std::size_t>(o.minComponentVoxels);
    netOpt.filters = o.filters;

    std::vector<int> connectivityChanges;
    for (std::size_t i = 1; i < rows.size(); ++i)
        if (rows[i].network.components != rows[i - 1].network.components)
            connectivityChanges.push_back(rows[i].step.iteration);
    TerminalProgress progress(global.quiet);
    progress.begin("crease " + o.method, o.iterations + 1);
    if (!rows.empty()) progress.advance(static_cast<std::int64_t>(rows.size()));
    levelset::StopRules rules;
    rules.maxIterations = o.iterations - (rows.empty() ? 0 : rows.back().step.iteration);
    double minEnergy = reference ? reference->minEnergy : HUGE_VAL;
    gStopSignal.store(0);
    struct SignalGuard {
        void (*oldInt)(int), (*oldTerm)(int);
        SignalGuard() : oldInt(std::signal(SIGINT, onStopSignal)), oldTerm(std::signal(SIGTERM, onStopSignal)) {}
        ~SignalGuard() {
            std::signal(SIGINT, oldInt);
            std::signal(SIGTERM, oldTerm);
        }
    } signalGuard;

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
        if (st.finite) minEnergy = std::min(minEnergy, st.energy);
        // snapshot first, then the row: a row always has its frame, and a kill between the two
        // costs at most this iteration, which --resume redoes
        const bool stopping = gStopSignal.load() != 0;
        if (o.saveEvery > 0 && st.iteration > 0 &&
            (st.iteration % o.saveEvery == 0 || st.iteration == o.iterations || stopping))
            writeSnapshot(snapshotsDir / frameName(st.iteration, ".vdb"), grid, st.iteration,
                          st.time, minEnergy);
        writeFileAtomically(outDir / "stats.csv", csvText(rows));
        std::ostringstream status;
        status << "energy " << std::setprecision(4) << st.energy << ", creases "
               << row.network.components;
        progress.status(status.str());
        progress.advance();
        return !stopping;
    };
    levelset::RunResult result = levelset::run(*evolver, rules, hook, nullptr, reference.get());
    progress.end();
    const int signal = gStopSignal.load();
    if (result.status == levelset::RunStatus::Ok && rows.back().step.iteration < o.iterations) {
        // the last saved snapshot is where --resume continues
        const int saved = latestSnapshot(snapshotsDir, rows.back().step.iteration, normalEvery);
        if (signal != 0) {
            result.reason = detail::concat("interrupted by signal ", signal, " at iteration ",
                                           rows.back().step.iteration);
        }
        if (saved < 0) result.reason += "; no snapshot saved (--save-every 0): cannot resume";
    }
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

    const bool interrupted = signal != 0 && rows.back().step.iteration < o.iterations;
    auto& res = manifest.results();
    res["status"] = interrupted ? "interrupted" : levelset::runStatusName(result.status);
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
    manifest.setStatus(interrupted ? "interrupted" : levelset::runStatusName(result.status),
                       result.reason);
    for (const Row& r : rows) {
        manifest.addOutput(framesDir / frameName(r.step.iteration, ".exr"));
        manifest.addOutput(framesDir / frameName(r.step.iteration, ".png"));
    }
    manifest.addOutput(outDir / "stats.csv");
    manifest.addOutput(outDir / "montage.png");
    manifest.addOutput(outDir / "report.txt");
    if (!movie.empty()) manifest.addOutput(movie);
    if (charts) manifest.addOutput(outDir / "crease.png");
    if (o.saveEvery > 0) {
        for (const Row& r : rows) {
            const fs::path snap = snapshotsDir / frameName(r.step.iteration, ".vdb");
            if (fs::exists(snap)) manifest.addOutput(snap);
        }
    }
    manifest.write(outDir);
    if (!global.quiet) std::cout << rep.str();
    if (interrupted) {
        std::cerr << "curvflow: experiment crease: " << result.reason << "; continue with --resume\n";
        return kExitFailed;
    }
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
    app->add_option("--save-every", o->saveEvery,
                    "save snapshots/NNNN.vdb every K iterations and at the end (0: never)");
    app->add_flag("--resume", o->resume,
                  "continue the interrupted run in --out from its last snapshot (same options; "
                  "--iterations may grow)");
    return {app, [o, app, &global] { return runCrease(*o, *app, global); }};
}

}  // namespace curvflow::experiments
