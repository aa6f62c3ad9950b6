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
#include "experiments/common/montage.h"
#include "experiments/common/option_groups.h"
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
    InputOptions input;
    EvolverOptions evolver;
    FrameOptions frame;
    OutputOptions output;
    double thresholdPerVoxel = 0.25;
    int minComponentVoxels = 8;
    bool noMovie = false;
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

/// The state of one run, shared by its phases.
struct CreaseRun {
    fs::path outDir, framesDir, snapshotsDir;
    std::string description;  ///< of the input
    levelset::EvolverParams params;
    std::unique_ptr<levelset::Evolver> evolver;
    int normalEvery = 1;  ///< the method's; a resumed run continues at one of its multiples
    render::RenderSettings frame;
    CreaseNetworkOptions network;
    std::vector<Row> rows;  ///< one per iteration done, 0 = the input
    std::unique_ptr<levelset::RunReference> reference;  ///< set when resumed
    std::vector<int> connectivityChanges;  ///< iterations where the crease count changed
    levelset::RunResult result;
    int signal = 0;  ///< that stopped the run; 0: none
    double evolveSeconds = 0, renderSeconds = 0, measureSeconds = 0;
    std::vector<int> montageIterations;
    std::string movie;  ///< empty: not made
    bool charts = false;
    std::string report;

    bool interrupted(int iterations) const {
        return signal != 0 && rows.back().step.iteration < iterations;
    }
};

/// Options checked before anything is loaded.
void checkOptions(const CreaseOptions& o) {
    o.frame.imageSize();
    o.frame.viewDirection();
    o.frame.shadingMode();
    CF_CHECK(ConfigError, o.evolver.iterations >= 1 && o.evolver.iterations <= 100000,
             "--iterations ", o.evolver.iterations, ": expected 1..100000");
    CF_CHECK(ConfigError, o.thresholdPerVoxel > 0 && o.frame.colorMax > 0,
             "--threshold and --color-max must be positive");
}

/// The input's level set and the evolver on it; the fixed camera and transfer function of
/// every frame (framed on the input, also when the run resumes).
void prepareEvolverAndFrame(const CreaseOptions& o, CreaseRun& run, Manifest& manifest,
                            const GlobalOptions& global) {
    const LoadedInput in = o.input.load(manifest, "input");
    run.description = in.description;
    openvdb::FloatGrid::Ptr phi = o.input.levelSet(in, manifest);
    CF_CHECK(ConfigError, phi->hasUniformVoxels(), o.input.input,
             ": the level set has non-cubic voxels; resample it first");
    const double dx = phi->voxelSize()[0];
    run.params = o.evolver.params(global.effectiveThreads() > 1);
    run.evolver = levelset::makeEvolver(o.evolver.method, phi, run.params);
    CF_CHECK(ConfigError, o.output.saveEvery >= 0, "--save-every must be >= 0");
    run.normalEvery = *run.evolver->params().normalEvery;

    render::RenderSettings& rs = run.frame;
    rs.camera = o.frame.camera(run.evolver->grid());
    rs.mode = render::Mode::Surface;
    rs.iso = 0.0;
    rs.filters = o.frame.filterSet();
    rs.inside = curvature::Inside::Lower;
    rs.transfer = render::TransferFunction::colorBy(curvature::Measure::Total, 0.0,
                                                     o.frame.colorMax / dx, "sequential");
    rs.shading = o.frame.shadingMode();
    rs.aovs = {"depth", "k1", "k2", "mean", "gauss", "total"};
    rs.threads = global.effectiveThreads();
}

/// --resume: the earlier run's manifest must have the same options (but kResumableChanges);
/// its rows up to the latest snapshot where the method processes its normals are kept, the
/// frames and snapshots after it removed, and the evolver restarts from that snapshot.
void resumeEarlierRun(const CreaseOptions& o, CreaseRun& run, Manifest& manifest) {
    const fs::path previous = run.outDir / "manifest.json";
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
    run.rows = rowsFromCsv(run.outDir / "stats.csv");
    CF_CHECK(IoError, !run.rows.empty(), (run.outDir / "stats.csv").string(),
             ": no rows to resume from");
    const int k = latestSnapshot(run.snapshotsDir, run.rows.back().step.iteration, run.normalEvery);
    CF_CHECK(IoError, k >= 0, run.snapshotsDir.string(), ": no snapshot to resume from (the run ",
             "saves one every --save-every iterations; ", o.evolver.method,
             " resumes at a multiple of ", run.normalEvery, ", where it processes its normals)");
    CF_CHECK(ConfigError, k < o.evolver.iterations, "--resume: the run already has ", k,
             " iterations; give --iterations above ", k, " to continue it");
    const fs::path snapshot = run.snapshotsDir / frameName(k, ".vdb");
    openvdb::io::File f(snapshot.string());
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
        throw IoError(detail::concat(snapshot.string(), ": cannot resume from this snapshot (",
                                     e.what(), ")"));
    }
    run.rows.resize(static_cast<std::size_t>(k) + 1);
    removeAfter(run.framesDir, k);
    removeAfter(run.snapshotsDir, k);
    // a killed run can leave a half-written frame or snapshot under its temporary name
    for (const fs::path& d : {run.outDir, run.framesDir, run.snapshotsDir}) removeStaleTemporaries(d);
    writeFileAtomically(run.outDir / "stats.csv", csvText(run.rows));
    run.evolver = levelset::makeEvolver(o.evolver.method, snap, run.params);
    run.evolver->resumeAt(k, time);
    run.reference = std::make_unique<levelset::RunReference>();
    run.reference->initial = run.rows.front().step;
    run.reference->minEnergy = minEnergy;
    manifest.setParameter("resumed_from_iteration", k);
}

/// The output folders, and (new runs) the record --resume needs should the run be killed.
void prepareOutput(const CreaseOptions& o, CreaseRun& run, Manifest& manifest) {
    makeOutputDir(run.framesDir);
    if (o.output.saveEvery > 0) makeOutputDir(run.snapshotsDir);
    if (!o.resume) {
        // a run that is killed leaves this record (status "running") for --resume
        manifest.setStatus("running");
        manifest.write(run.outDir);
    }
    run.network.thresholdPerVoxel = o.thresholdPerVoxel;
    CF_CHECK(ConfigError, o.minComponentVoxels >= 1, "--min-component must be >= 1");
    run.network.minComponentVoxels = static_cast<std::size_t>(o.minComponentVoxels);
    run.network.filters = o.frame.filters;
    for (std::size_t i = 1; i < run.rows.size(); ++i)
        if (run.rows[i].network.components != run.rows[i - 1].network.components)
            run.connectivityChanges.push_back(run.rows[i].step.iteration);
}

/// Evolve; every iteration (and the input) is rendered, its crease network measured and its
/// row written, with a snapshot every --save-every, at the last iteration and on a stop
/// signal (Ctrl-C, kill -TERM: the iteration being written is finished, then the run stops).
void evolveAndRender(const CreaseOptions& o, CreaseRun& run, const GlobalOptions& global) {
    std::vector<Row>& rows = run.rows;
    TerminalProgress progress(global.quiet);
    progress.begin("crease " + o.evolver.method, o.evolver.iterations + 1);
    if (!rows.empty()) progress.advance(static_cast<std::int64_t>(rows.size()));
    levelset::StopRules rules = o.evolver.stopRules();
    rules.maxIterations = o.evolver.iterations - (rows.empty() ? 0 : rows.back().step.iteration);
    double minEnergy = run.reference ? run.reference->minEnergy : HUGE_VAL;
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
        const render::Image img = render::render(grid, run.frame, &stats);
        render::writeExr(run.framesDir / frameName(st.iteration, ".exr"), img,
                         render::renderMetadata(grid, run.frame, &stats));
        render::writePng(run.framesDir / frameName(st.iteration, ".png"), img);
        row.renderSeconds = tr.seconds();
        WallTimer tm;
        row.network = measureCreaseNetwork(grid, run.network);
        row.measureSeconds = tm.seconds();
        if (!rows.empty() && rows.back().network.components != row.network.components)
            run.connectivityChanges.push_back(st.iteration);
        rows.push_back(row);
        if (st.finite) minEnergy = std::min(minEnergy, st.energy);
        // snapshot first, then the row: a row always has its frame, and a kill between the two
        // costs at most this iteration, which --resume redoes
        const bool stopping = gStopSignal.load() != 0;
        if (o.output.saveEvery > 0 && st.iteration > 0 &&
            (st.iteration % o.output.saveEvery == 0 || st.iteration == o.evolver.iterations ||
             stopping))
            writeSnapshot(run.snapshotsDir / frameName(st.iteration, ".vdb"), grid, st.iteration,
                          st.time, minEnergy);
        writeFileAtomically(run.outDir / "stats.csv", csvText(rows));
        std::ostringstream status;
        status << "energy " << std::setprecision(4) << st.energy << ", creases "
               << row.network.components;
        progress.status(status.str());
        progress.advance();
        return !stopping;
    };
    run.result = levelset::run(*run.evolver, rules, hook, nullptr, run.reference.get());
    progress.end();
    run.signal = gStopSignal.load();
}

/// Why a run that ended early stopped, and the wall time of each phase.
void finishStatusAndTimes(const CreaseOptions& o, CreaseRun& run, Manifest& manifest) {
    levelset::RunResult& result = run.result;
    if (result.status == levelset::RunStatus::Ok &&
        run.rows.back().step.iteration < o.evolver.iterations) {
        // the last saved snapshot is where --resume continues
        const int saved =
            latestSnapshot(run.snapshotsDir, run.rows.back().step.iteration, run.normalEvery);
        if (run.signal != 0) {
            result.reason = detail::concat("interrupted by signal ", run.signal, " at iteration ",
                                           run.rows.back().step.iteration);
        }
        if (saved < 0) result.reason += "; no snapshot saved (--save-every 0): cannot resume";
    }
    for (const Row& r : run.rows) {
        run.evolveSeconds += r.step.seconds;
        run.renderSeconds += r.renderSeconds;
        run.measureSeconds += r.measureSeconds;
    }
    manifest.addPhaseSeconds("evolve", run.evolveSeconds);
    manifest.addPhaseSeconds("render", run.renderSeconds);
    manifest.addPhaseSeconds("crease-network", run.measureSeconds);
}

/// montage.png of six frames spread over the run (Fig. 10), movie.mp4 (with ffmpeg, unless
/// --no-movie) and the charts of stats.csv.
void writeMontageMovieAndCharts(const CreaseOptions& o, CreaseRun& run, Manifest& manifest) {
    const int n = static_cast<int>(run.rows.size());
    for (int k = 0; k < std::min(6, n); ++k) {
        const int idx = (n <= 6) ? k : static_cast<int>(std::lround(k * (n - 1) / 5.0));
        run.montageIterations.push_back(run.rows[idx].step.iteration);
    }
    manifest.phase("montage", [&] {
        std::vector<render::Image> picks;
        std::vector<std::string> labels;
        for (int it : run.montageIterations) {
            picks.push_back(render::readExr(run.framesDir / frameName(it, ".exr")));
            labels.push_back(std::to_string(it));
        }
        render::writePng(run.outDir / "montage.png", montage(picks, 3, labels), std::nullopt);
    });
    if (!o.noMovie && runQuiet("command -v ffmpeg")) {
        manifest.phase("movie", [&] {
            const fs::path tmp = run.outDir / ".movie.tmp.mp4";
            const std::string cmd = "ffmpeg -y -loglevel error -framerate 10 -i " +
                                    shellQuote((run.framesDir / "%04d.png").string()) +
                                    " -pix_fmt yuv420p -vf " + shellQuote("pad=ceil(iw/2)*2:ceil(ih/2)*2") + " " +
                                    shellQuote(tmp.string());
            if (runQuiet(cmd)) {
                fs::rename(tmp, run.outDir / "movie.mp4");
                run.movie = (run.outDir / "movie.mp4").string();
            } else {
                fs::remove(tmp);
            }
        });
    }
    run.charts = manifest.phase(
        "charts", [&] { return runPlot("crease", run.outDir / "stats.csv", run.outDir); });
}

/// report.txt: what ran, how it ended, the energy and the crease network's course.
void writeReport(const CreaseOptions& o, CreaseRun& run) {
    const std::vector<Row>& rows = run.rows;
    const Row& last = rows.back();
    const double perIterEvolve = rows.size() > 1 ? run.evolveSeconds / (rows.size() - 1) : 0.0;
    const double perIterRender = run.renderSeconds / rows.size();
    std::ostringstream rep;
    rep << std::setprecision(4);
    rep << "curvflow experiment crease\n"
        << "  input        " << run.description << "\n"
        << "  method       " << o.evolver.method << " (conductance " << o.evolver.conductance
        << ", dt " << run.evolver->dt() << " = " << o.evolver.dtFactor << " x stable bound)\n"
        << "  status       " << levelset::runStatusName(run.result.status) << ": "
        << run.result.reason << "\n"
        << "  iterations   " << run.result.iterations << ", simulated time " << last.step.time
        << "\n"
        << "  energy       " << rows.front().step.energy << " -> " << last.step.energy
        << " (integral of kT^2 dA)\n"
        << "  creases      threshold " << o.thresholdPerVoxel << "/voxel: components "
        << rows.front().network.components << " -> " << last.network.components
        << ", area fraction " << rows.front().network.areaFraction << " -> "
        << last.network.areaFraction << "\n"
        << "  connectivity changes at iterations";
    if (run.connectivityChanges.empty()) rep << " (none)";
    for (int it : run.connectivityChanges) rep << ' ' << it;
    rep << "\n"
        << "  time/iter    evolve " << perIterEvolve << " s, render " << perIterRender
        << " s, crease measure " << run.measureSeconds / rows.size() << " s\n"
        << "  frames       " << (run.framesDir / "NNNN.exr").string() << " and .png ("
        << rows.size() << " each)\n"
        << "  montage      " << (run.outDir / "montage.png").string() << " (iterations";
    for (int it : run.montageIterations) rep << ' ' << it;
    rep << ")\n"
        << "  movie        "
        << (run.movie.empty() ? std::string("(ffmpeg not installed)") : run.movie) << "\n"
        << "  stats        " << (run.outDir / "stats.csv").string() << "\n"
        << "  charts       "
        << (run.charts ? (run.outDir / "crease.png").string() + ", .svg" : std::string("(not made)"))
        << "\n";
    run.report = rep.str();
    writeFileAtomically(run.outDir / "report.txt", run.report);
}

/// The results and every output in manifest.json.
void writeManifest(const CreaseOptions& o, const CreaseRun& run, Manifest& manifest) {
    const std::vector<Row>& rows = run.rows;
    const bool interrupted = run.interrupted(o.evolver.iterations);
    const std::string status =
        interrupted ? "interrupted" : levelset::runStatusName(run.result.status);
    auto& res = manifest.results();
    res["status"] = status;
    res["reason"] = run.result.reason;
    res["iterations"] = run.result.iterations;
    res["energy_initial"] = rows.front().step.energy;
    res["energy_final"] = rows.back().step.energy;
    res["crease_components_initial"] = rows.front().network.components;
    res["crease_components_final"] = rows.back().network.components;
    res["connectivity_changes"] = run.connectivityChanges;
    res["seconds_per_iteration_evolve"] =
        rows.size() > 1 ? run.evolveSeconds / (rows.size() - 1) : 0.0;
    res["seconds_per_iteration_render"] = run.renderSeconds / rows.size();
    res["camera"] = run.frame.camera.describe();
    manifest.setStatus(status, run.result.reason);
    for (const Row& r : rows) {
        manifest.addOutput(run.framesDir / frameName(r.step.iteration, ".exr"));
        manifest.addOutput(run.framesDir / frameName(r.step.iteration, ".png"));
    }
    manifest.addOutput(run.outDir / "stats.csv");
    manifest.addOutput(run.outDir / "montage.png");
    manifest.addOutput(run.outDir / "report.txt");
    if (!run.movie.empty()) manifest.addOutput(run.movie);
    if (run.charts) manifest.addOutput(run.outDir / "crease.png");
    if (o.output.saveEvery > 0) {
        for (const Row& r : rows) {
            const fs::path snap = run.snapshotsDir / frameName(r.step.iteration, ".vdb");
            if (fs::exists(snap)) manifest.addOutput(snap);
        }
    }
    manifest.write(run.outDir);
}

int runCrease(const CreaseOptions& o, const CLI::App& app, const GlobalOptions& global) {
    Manifest manifest("experiment crease", global);
    manifest.recordOptions(app);
    checkOptions(o);
    CreaseRun run;
    run.outDir = o.output.path();
    run.framesDir = run.outDir / "frames";
    run.snapshotsDir = run.outDir / "snapshots";
    prepareEvolverAndFrame(o, run, manifest, global);
    if (o.resume) resumeEarlierRun(o, run, manifest);
    prepareOutput(o, run, manifest);
    evolveAndRender(o, run, global);
    finishStatusAndTimes(o, run, manifest);
    writeMontageMovieAndCharts(o, run, manifest);
    writeReport(o, run);
    writeManifest(o, run, manifest);
    if (!global.quiet) std::cout << run.report;
    if (run.interrupted(o.evolver.iterations)) {
        std::cerr << "curvflow: experiment crease: " << run.result.reason
                  << "; continue with --resume\n";
        return kExitFailed;
    }
    // a diverged or collapsed run is a result, reported with its own status
    return kExitOk;
}

}  // namespace

Command addCreaseExperiment(CLI::App& experiment, const GlobalOptions& global) {
    auto o = std::make_shared<CreaseOptions>();
    CLI::App* app = experiment.add_subcommand(
        "crease", "crease-network evolution under curvature flow, every iteration rendered "
                  "(Fig. 10): colour is total curvature, 0 .. --color-max per voxel; a "
                  "snapshot is also saved at the last iteration");
    app->option_defaults()->always_capture_default();
    o->input.add(*app, InputOptions::Spec()
                           .inputDefault("scene:csg,voxels=48,noise=0.3,seed=7")
                           .iso(std::nan(""))
                           .inside("higher")
                           .voxels(96));
    o->evolver.add(*app, EvolverOptions::Spec().method("aniso").iterations(40));
    o->frame.add(*app, FrameOptions::Spec()
                           .size("256x256")
                           .view("0.9,-1.4,1.0")
                           .fixedUp("0,0,1")
                           .filters()
                           .shading()
                           .colorMax(0.5));
    app->add_option("--threshold", o->thresholdPerVoxel,
                    "total-curvature threshold of the crease network, 1/voxel");
    app->add_option("--min-component", o->minComponentVoxels,
                    "crease regions of fewer voxels are not counted");
    o->output.add(*app, OutputOptions::Spec().out("out/crease").saveEvery(10));
    app->add_flag("--no-movie", o->noMovie, "do not encode movie.mp4 even when ffmpeg exists");
    app->add_flag("--resume", o->resume,
                  "continue the interrupted run in --out from its last snapshot (same options; "
                  "--iterations may grow)");
    return {app, [o, app, &global] { return runCrease(*o, *app, global); }};
}

}  // namespace curvflow::experiments
