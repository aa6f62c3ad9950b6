// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/bench_smooth.cc
/// @brief `curvflow bench smooth`: ms per iteration, band-voxel updates per second and error
/// against the true shape, for our evolvers and, in the same run, OpenVDB 10's
/// LevelSetFilter::meanCurvature and ITK 5.2's fourth-order level-set filters (DESIGN.md
/// anchors).
///
/// ITK is raced through `curvflow-itk-smooth` (bench/itk/, built only when ITK 5.2 is found),
/// looked for next to this program or given by `--itk PATH`. Each scene is written as a dense
/// NRRD of the signed distance in voxels (unit spacing, the index box of the grid's active
/// voxels plus kItkPadVoxels), the ITK filter runs on it in a child process that times
/// Update() alone, its state after chosen iterations is read back onto the scene's transform
/// and measured with the same shapeError() our rows use. Without the executable the output
/// and the manifest say so, and there are no ITK rows.
#include <openvdb/tools/LevelSetFilter.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "curvature/util/timer.h"
#include "curvature/volume_io.h"
#include "experiments/cli/commands.h"
#include "experiments/common/options.h"
#include "experiments/common/voxel_nrrd.h"
#include "levelset/evolver.h"
#include "levelset/narrow_band.h"
#include "levelset/scenes.h"

namespace curvflow::experiments {

namespace {

namespace fs = std::filesystem;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
/// Voxels of padding around the active box in the NRRD handed to ITK: its sparse field keeps
/// 7 layers each side of the front (NumberOfLayers = ceil(CurvatureBandWidth 3.5 + 3)).

struct BenchOptions {
    int voxels = 64;
    double noise = 0.5;
    int iterations = 20;
    int sphereVoxels = 80;  ///< DESIGN.md anchor: SDF sphere of radius 40 voxels
    std::string out = "out/bench-smooth";
    std::string itk;            ///< curvflow-itk-smooth; empty: next to this program
    bool noItk = false;
    int itkIterations = 0;      ///< 0: 5 x iterations
    double itkConductance = -1; ///< < 0: matched to ours (sqrt(2) mu, see conductance note)
    int raceRepeats = 3;        ///< runs of each side of every ITK race row; the fastest is kept
};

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

/// Error (voxels) and cumulative stepping time (ms) after each iteration; index 0 = input.
struct Curve {
    std::vector<double> err, ms;
};

Row runOurs(const std::string& sceneSpec, const std::string& method, int iterations,
            double dtFactor, int renorm, bool threaded, Curve* curve = nullptr,
            int renormEvery = levelset::EvolverParams{}.renormEvery,
            std::optional<levelset::RenormScheme> scheme = std::nullopt,  // the method's default
            std::optional<int> normalEvery = std::nullopt,   // the method's default
            std::optional<int> normalIterations = std::nullopt) {  // the default
    levelset::EvolverParams p;
    if (normalIterations) p.normalIterations = *normalIterations;
    p.dtFactor = dtFactor;
    p.renormIterations = renorm;
    p.renormEvery = renormEvery;
    p.renormScheme = scheme;
    p.normalEvery = normalEvery;
    p.threaded = threaded;
    auto e = levelset::makeEvolver(method, levelset::makeScene(sceneSpec), p);
    levelset::StopRules rules;
    rules.maxIterations = iterations;
    levelset::SceneSpec truth = levelset::parseSceneSpec(sceneSpec);
    truth.noiseVoxels = 0.0;
    double renormSeconds = 0.0, stepSeconds = 0.0;
    std::size_t updates = 0;
    int renormalisations = 0;
    const levelset::RunResult r =
        levelset::run(*e, rules, [&](const openvdb::FloatGrid& g, const levelset::StepStats& s) {
            renormSeconds += s.renormSeconds;
            renormalisations += s.renormSeconds > 0.0;
            if (s.iteration > 0) {
                updates += s.bandVoxels;
                stepSeconds += s.seconds;
            }
            if (curve) {  // hook time is not counted in r.seconds
                curve->err.push_back(levelset::shapeError(g, truth).rmsVoxels);
                curve->ms.push_back(1e3 * stepSeconds);
            }
            return true;
        });
    Row row;
    row.scene = sceneSpec;
    row.method = method;
    row.iterations = r.iterations;
    row.time = e->time();
    row.msPerIteration = r.iterations ? 1e3 * r.seconds / r.iterations : 0.0;
    row.updatesPerSecond = r.seconds > 0 ? double(updates) / r.seconds : 0.0;
    row.rmsErrorVoxels = levelset::shapeError(e->grid(), truth).rmsVoxels;
    row.renormFraction = r.seconds > 0 ? renormSeconds / r.seconds : 0.0;
    row.energy = r.last.energy;
    row.renormEvery = p.renormEvery;
    row.renormalisations = renormalisations;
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

// ---- ITK ----

/// One ITK filter run on one scene, measured after iterations 1..n and a few more up to m.
struct ItkRun {
    bool ok = false;
    std::string reason;            ///< why not ok
    nlohmann::json info;           ///< curvflow-itk-smooth's JSON line
    std::string command;
    std::filesystem::path json;    ///< where its JSON line was written
    std::map<int, double> errAt;   ///< iteration -> RMS error (voxels); 0 = the input
    double dx = 0;

    double cumulativeMs(int k) const { return k > 0 ? info["cumulative_ms"][k - 1].get<double>() : 0.0; }
    double timeWorld(int k) const {  // sum of ITK's dt (voxel^2) -> world units^2
        double t = 0;
        for (int i = 0; i < k; ++i) t += info["dt"][i].get<double>();
        return t * dx * dx;
    }
    double activeSum(int k) const {
        double s = 0;
        for (int i = 0; i < k; ++i) s += info["active"][i].get<double>();
        return s;
    }
};

ItkRun runItk(const fs::path& exe, const std::string& sceneSpec, const std::string& filter, int n,
              int m, double conductance, int threads, const fs::path& dir) {
    ItkRun run;
    auto grid = levelset::makeScene(sceneSpec);
    run.dx = grid->voxelSize()[0];
    const levelset::SceneSpec spec = levelset::parseSceneSpec(sceneSpec);
    levelset::SceneSpec truth = spec;
    truth.noiseVoxels = 0.0;
    const openvdb::CoordBBox box = itkBox(*grid);
    std::ostringstream tagStream;
    tagStream << spec.name << spec.voxels << (spec.noiseVoxels > 0 ? "-noisy" : "");
    const std::string tag = tagStream.str();
    const fs::path input = dir / (tag + ".nrrd");
    writeVoxelNrrd(input, *grid, box);  // always: the name does not hold noise and seed
    run.errAt[0] = levelset::shapeError(*grid, truth).rmsVoxels;

    std::set<int> snaps;
    for (int k = 1; k <= n; ++k) snaps.insert(k);
    for (double f : {1.5, 2.0, 3.0, 4.0, 5.0, 7.5, 10.0}) {
        const int k = int(std::lround(f * n));
        if (k <= m) snaps.insert(k);
    }
    snaps.insert(m);
    std::ostringstream list;
    for (int k : snaps) list << (list.tellp() > 0 ? "," : "") << k;
    const fs::path prefix = dir / (tag + "-" + filter + "-");
    const fs::path output = dir / (tag + "-" + filter + "-out.nrrd");
    const fs::path json = dir / (tag + "-" + filter + ".json");
    run.json = json;
    const fs::path log = dir / (tag + "-" + filter + ".log");
    std::ostringstream cmd;
    cmd << shellQuote(exe.string()) << " --input " << shellQuote(input.string()) << " --output "
        << shellQuote(output.string()) << " --filter " << filter << " --iterations " << m
        << " --threads " << threads;
    if (filter == "aniso") cmd << " --conductance " << std::setprecision(9) << conductance;
    cmd << " --snapshots " << list.str() << " --snapshot-prefix " << shellQuote(prefix.string());
    run.command = cmd.str();
    // The child's stdout goes to a temporary name, renamed once it exited 0 (no half file).
    const fs::path jsonTmp = dir / (".tmp-" + tag + "-" + filter + ".json");
    const int rc = std::system((run.command + " > " + shellQuote(jsonTmp.string()) + " 2> " +
                                shellQuote(log.string()))
                                   .c_str());
    {
        std::error_code ec;
        if (rc == 0) fs::rename(jsonTmp, json, ec);
        fs::remove(jsonTmp, ec);
    }
    auto cleanup = [&] {
        std::error_code ec;
        if (fs::exists(log) && fs::file_size(log, ec) == 0) fs::remove(log, ec);
        for (int k : snaps) {
            std::ostringstream name;
            name << prefix.string() << std::setw(4) << std::setfill('0') << k << ".nrrd";
            fs::remove(name.str(), ec);
        }
        fs::remove(output, ec);
    };
    if (rc != 0) {
        std::string why = fs::exists(log) ? readFile(log) : std::string();
        if (auto p = why.find('\n'); p != std::string::npos) why.resize(p);
        run.reason = "curvflow-itk-smooth failed (exit status " + std::to_string(rc) + ")" +
                     (why.empty() ? "" : ": " + why);
        cleanup();
        return run;
    }
    try {
        run.info = nlohmann::json::parse(readFile(json));
        for (int k : snaps) {
            std::ostringstream name;
            name << prefix.string() << std::setw(4) << std::setfill('0') << k << ".nrrd";
            run.errAt[k] = levelset::shapeError(*readVoxelNrrd(name.str(), *grid, box), truth).rmsVoxels;
        }
        run.ok = true;
    } catch (const std::exception& e) {
        run.reason = std::string("reading curvflow-itk-smooth's results: ") + e.what();
    }
    cleanup();
    return run;
}

Row itkRow(const ItkRun& r, const std::string& sceneSpec, const std::string& filter, int k,
           const Row& ours) {
    Row row;
    row.scene = sceneSpec;
    row.method = "itk-" + filter;
    row.iterations = k;
    row.time = r.timeWorld(k);
    const double ms = r.cumulativeMs(k);
    row.msPerIteration = ms / k;
    row.updatesPerSecond = ms > 0 ? r.activeSum(k) / (ms / 1e3) : 0.0;
    row.rmsErrorVoxels = r.errAt.at(k);
    row.renormFraction = kNaN;
    row.bandVoxels = r.info["layer_voxels"].get<std::size_t>();
    row.status = "ok";
    row.pairedWith = ours.method;
    row.itkOverOursMs = row.msPerIteration / ours.msPerIteration;
    return row;
}

/// The equal-error comparison of one ITK run with our run of the same scene and kind.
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
                      const Curve& curve, const ItkRun& r) {
    EqualError e;
    e.scene = scene;
    e.itkMethod = "itk-" + filter;
    e.ourMethod = ours.method;
    e.iterations = ours.iterations;
    e.ourErr = ours.rmsErrorVoxels;
    e.ourMs = curve.ms.back();
    e.itkErr = r.errAt.at(e.iterations);
    e.itkMs = r.cumulativeMs(e.iterations);
    e.itkRunIterations = r.errAt.rbegin()->first;
    for (const auto& [k, err] : r.errAt) {
        if (k > 0 && err <= e.ourErr) {
            e.itkItersToOurErr = k;
            e.itkMsToOurErr = r.cumulativeMs(k);
            break;
        }
    }
    for (std::size_t j = 1; j < curve.err.size(); ++j) {
        if (curve.err[j] <= e.itkErr) {
            e.ourItersToItkErr = int(j);
            e.ourMsToItkErr = curve.ms[j];
            break;
        }
    }
    return e;
}

std::string num(double v) {
    if (!std::isfinite(v)) return "";
    std::ostringstream o;
    o << std::setprecision(6) << v;
    return o.str();
}

std::string csvText(const std::vector<Row>& rows) {
    std::ostringstream o;
    o << std::setprecision(6)
      << "scene,method,iterations,time,ms_per_iteration,band_voxel_updates_per_second,"
         "rms_error_voxels,renorm_fraction,band_voxels,status,paired_with,itk_over_ours_ms,"
         "energy,renorm_every,renormalisations\n";
    for (const Row& r : rows) {
        o << '"' << r.scene << "\"," << r.method << ',' << r.iterations << ',' << r.time << ','
          << r.msPerIteration << ',' << r.updatesPerSecond << ',' << r.rmsErrorVoxels << ','
          << num(r.renormFraction) << ',' << r.bandVoxels << ',' << r.status << ','
          << r.pairedWith << ',' << num(r.itkOverOursMs) << ',' << num(r.energy) << ','
          << r.renormEvery << ',' << r.renormalisations << '\n';
    }
    return o.str();
}

std::string equalErrorCsv(const std::vector<EqualError>& rows) {
    std::ostringstream o;
    o << "scene,itk_method,our_method,iterations,our_rms_error_voxels,itk_rms_error_voxels,"
         "our_ms,itk_ms,itk_over_ours_ms,itk_iterations_to_our_error,itk_ms_to_our_error,"
         "itk_over_ours_ms_at_our_error,our_iterations_to_itk_error,our_ms_to_itk_error,"
         "itk_run_iterations\n";
    for (const EqualError& e : rows) {
        o << '"' << e.scene << "\"," << e.itkMethod << ',' << e.ourMethod << ',' << e.iterations
          << ',' << num(e.ourErr) << ',' << num(e.itkErr) << ',' << num(e.ourMs) << ','
          << num(e.itkMs) << ',' << num(e.itkMs / e.ourMs) << ','
          << (e.itkItersToOurErr > 0 ? std::to_string(e.itkItersToOurErr) : "") << ','
          << num(e.itkMsToOurErr) << ',' << num(e.itkMsToOurErr / e.ourMs) << ','
          << (e.ourItersToItkErr > 0 ? std::to_string(e.ourItersToItkErr) : "") << ','
          << num(e.ourMsToItkErr) << ',' << e.itkRunIterations << '\n';
    }
    return o.str();
}

/// curvflow-itk-smooth next to this program (/proc/self/exe), or empty when absent.
fs::path findItk(const std::string& given) {
    if (!given.empty()) {
        CF_CHECK(ConfigError, fs::exists(given), "--itk: '", given, "' does not exist");
        return given;
    }
    std::error_code ec;
    const fs::path self = fs::read_symlink("/proc/self/exe", ec);
    if (ec) return {};
    const fs::path p = self.parent_path() / "curvflow-itk-smooth";
    return fs::exists(p) ? p : fs::path();
}

int runBench(const BenchOptions& o, const CLI::App& app, const GlobalOptions& global) {
    CF_CHECK(ConfigError, o.iterations >= 2, "--iterations must be >= 2");
    CF_CHECK(ConfigError, o.raceRepeats >= 1, "--race-repeats must be >= 1, got ", o.raceRepeats);
    const int itkIterations = o.itkIterations > 0 ? o.itkIterations : 5 * o.iterations;
    CF_CHECK(ConfigError, itkIterations >= o.iterations,
             "--itk-iterations must be >= --iterations (", o.iterations, "), got ", itkIterations);
    Manifest manifest("bench smooth", global);
    manifest.recordOptions(app);
    const bool threaded = global.effectiveThreads() > 1;
    const int kRenorm = levelset::EvolverParams{}.renormIterations;  // our default
    // ITK's fourth-order filters step dt = 1/(2 dim) = dx^2/6 (LevelSetFunction's curvature
    // bound; measured: simulated_time_voxels2 / iterations), our stableDt() at factor 1: the
    // race runs ours at that factor, so both are at equal simulated time after each iteration.
    constexpr double kItkDtFactor = 1.0;
    // ITK's normal processing (Isotropic/AnisotropicFourthOrderLevelSetImageFilter): 25
    // sub-steps of dt 0.5/dim = 1/6 voxel^2 (4.17 voxel^2 of diffusion) once per
    // MaxRefitIteration = 100 iterations, or when the interface leaves the normals' band. Ours
    // with the same schedule: 33 sub-steps of 1/8 (4.125 voxel^2), every 100th iteration or
    // after a band rebuild.
    constexpr int kItkNormalSubsteps = 33, kItkNormalEvery = 100;
    const double mu = levelset::EvolverParams{}.conductance;
    // ITK's flux stop is exp(-|dN/dx_i|^2 / K^2) per face with K = NormalProcessConductance +
    // 0.001; ours exp(-|grad N|^2 dx^2 / (2 mu^2)): K = sqrt(2) mu matches across a crease
    // normal to one axis.
    const double itkConductance =
        o.itkConductance >= 0 ? o.itkConductance : std::sqrt(2.0) * mu - 0.001;
    const fs::path itkExe = o.noItk ? fs::path() : findItk(o.itk);
    const bool haveItk = !itkExe.empty();
    const fs::path itkDir = fs::path(o.out) / "itk";
    makeOutputDir(o.out);
    if (haveItk) makeOutputDir(itkDir);

    std::vector<Row> rows;
    std::vector<EqualError> equal;
    nlohmann::json itkRuns = nlohmann::json::array();
    // error against our time and ITK's, per iteration (ITK's at its snapshot iterations):
    // race_curves.csv, and the chart made from it
    std::ostringstream curves;
    curves << "scene,method,iteration,ms,rms_error_voxels\n" << std::setprecision(9);
    auto show = [&](const Row& r) {
        rows.push_back(r);
        if (!global.quiet) {
            std::cout << std::left << std::setw(34) << r.scene << std::setw(12) << r.method
                      << std::right << std::fixed << std::setprecision(1) << std::setw(9)
                      << r.msPerIteration << " ms/it " << std::setprecision(2) << std::setw(6)
                      << r.updatesPerSecond / 1e6 << " M upd/s  err " << std::setprecision(3)
                      << r.rmsErrorVoxels << " vox  band " << r.bandVoxels;
            if (std::isfinite(r.renormFraction)) {
                std::cout << "  renorm " << std::setprecision(0) << 100 * r.renormFraction << "%";
            }
            if (r.renormEvery > 0) {
                std::cout << "  E " << std::setprecision(1) << r.energy << "  renorms "
                          << r.renormalisations;
            }
            if (!r.pairedWith.empty()) {
                std::cout << "  it " << r.iterations << "  " << std::setprecision(2)
                          << r.itkOverOursMs << "x " << r.pairedWith << "'s ms/it";
            }
            std::cout << "  " << r.status << "\n";
        }
    };
    // Our runs raced against ITK on `spec`, at ITK's dt (kItkDtFactor), so iteration k of
    // both is the same simulated time, with curves: [0] the method's defaults (ITK's rows are
    // paired with it), [1] ITK's schedule, and for aniso [2] ITK's schedule with second-order
    // ENO renormalisation (iso's default scheme; aniso's default HJWENO5 keeps creases better
    // at our own schedule, README, *The renormalisation's scheme*).
    using Ours = std::vector<std::pair<Row, Curve>>;
    auto runOursForItk = [&](const std::string& spec, const char* method, std::size_t which) {
        Curve curve;
        Row row = which == 0
                      ? runOurs(spec, method, o.iterations, kItkDtFactor, kRenorm, threaded, &curve)
                      : runOurs(spec, method, o.iterations, kItkDtFactor, kRenorm, threaded,
                                &curve, levelset::EvolverParams{}.renormEvery,
                                which == 2 ? std::optional(levelset::RenormScheme::Second)
                                           : std::nullopt,
                                kItkNormalEvery, kItkNormalSubsteps);
        if (which == 1) row.method += "/itk-schedule";
        if (which == 2) row.method += "/itk-schedule+second";
        return std::make_pair(std::move(row), std::move(curve));
    };
    auto configurations = [&](const char* method) -> std::size_t {
        return !haveItk ? 1 : std::string(method) == "aniso" ? 3 : 2;
    };
    // Every side of the race is the fastest of raceRepeats runs (the runs compute the same
    // surfaces, only their time varies; ITK's to iteration o.iterations, the timed point). The
    // repeats are interleaved: each runs all of ours on `spec` and then ITK's two filters
    // once, so a slow phase of this shared machine (they last seconds to minutes) tends to
    // fall on both sides instead of on one. `methods`: ours to race (iso, aniso).
    auto race = [&](const std::string& spec, const std::vector<const char*>& methods) {
        std::map<std::string, Ours> ours;
        std::map<std::string, ItkRun> itk;
        const int repeats = haveItk ? o.raceRepeats : 1;
        for (int rep = 0; rep < repeats; ++rep) {
            for (const char* method : methods) {
                Ours& mine = ours[method];
                mine.resize(configurations(method));
                for (std::size_t which = 0; which < mine.size(); ++which) {
                    auto run = runOursForItk(spec, method, which);
                    if (rep == 0 || run.first.msPerIteration < mine[which].first.msPerIteration) {
                        mine[which] = std::move(run);
                    }
                }
            }
            if (!haveItk) continue;
            for (const char* filter : methods) {
                auto it = itk.find(filter);
                if (it != itk.end() && !it->second.ok) continue;  // failed: reported as such
                ItkRun run = runItk(itkExe, spec, filter, o.iterations, itkIterations,
                                    itkConductance, global.effectiveThreads(), itkDir);
                if (it == itk.end()) {
                    itk.emplace(filter, std::move(run));
                } else if (!run.ok || run.cumulativeMs(o.iterations) <
                                          it->second.cumulativeMs(o.iterations)) {
                    it->second = std::move(run);
                }
            }
        }
        for (const char* method : methods) {
            for (const auto& [row, curve] : ours[method]) show(row);
        }
        for (const char* filter : methods) {
            if (!haveItk) break;
            ItkRun& r = itk[filter];
            const Ours& mine = ours[filter];
            const Row& paired = mine.front().first;
            // itk/*.json holds the kept run's line (the later runs wrote the same path)
            if (r.ok && o.raceRepeats > 1) writeFileAtomically(r.json, r.info.dump() + "\n");
            nlohmann::json j{{"scene", spec}, {"filter", filter}, {"command", r.command},
                             {"ok", r.ok}};
            if (!r.ok) {
                j["reason"] = r.reason;
                itkRuns.push_back(j);
                std::cout << spec << "  itk-" << filter << ": " << r.reason << "\n";
                continue;
            }
            for (const char* key : {"update_ms", "init_ms", "normals_ms", "normal_process_calls",
                                    "simulated_time_voxels2", "active_layer_voxels",
                                    "layer_voxels", "normal_process_conductance", "threads"}) {
                j[key] = r.info[key];
            }
            nlohmann::json errs = nlohmann::json::object();
            for (const auto& [k, err] : r.errAt) errs[std::to_string(k)] = err;
            j["rms_error_voxels_at_iteration"] = errs;
            itkRuns.push_back(j);
            show(itkRow(r, spec, filter, o.iterations, paired));
            if (itkIterations > o.iterations) show(itkRow(r, spec, filter, itkIterations, paired));
            for (const auto& [row, curve] : mine) equal.push_back(equalError(spec, filter, row, curve, r));
            for (const auto& [k, err] : r.errAt) {
                curves << '"' << spec << "\",itk-" << filter << ',' << k << ','
                       << r.cumulativeMs(k) << ',' << err << '\n';
            }
        }
        for (const char* method : methods) {
            if (!haveItk) break;
            for (const auto& [row, curve] : ours[method]) {
                for (std::size_t k = 0; k < curve.err.size(); ++k) {
                    curves << '"' << spec << "\"," << row.method << ',' << k << ','
                           << curve.ms[k] << ',' << curve.err[k] << '\n';
                }
            }
        }
        return ours;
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
    // (the anchor sphere's aniso rows exist only to pair with ITK's)
    const Row oursIso =
        race(sphere, haveItk ? std::vector<const char*>{"iso", "aniso"}
                             : std::vector<const char*>{"iso"})["iso"].front().first;

    // 2. Noisy sphere, torus, csg at equal simulated time: every row takes dt = dx^2/6 per
    //    iteration, ITK's step (mcf's kappa-time and OpenVDB's meanCurvature's too).
    for (const char* name : {"sphere", "torus", "csg"}) {
        std::ostringstream spec;
        spec << name << ",voxels=" << o.voxels << ",noise=" << o.noise << ",seed=1";
        show(runOurs(spec.str(), "mcf", o.iterations, kItkDtFactor, kRenorm, threaded));
        show(runOpenVdb(spec.str(), int(std::lround(o.iterations * kItkDtFactor))));
        race(spec.str(), {"iso", "aniso"});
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

    // One run of a speed-against-accuracy study, as a manifest entry: `what` names its setting.
    auto studyEntry = [](const std::string& scene, const char* method, const char* key,
                         const nlohmann::json& what, int n, const Row& r) {
        return nlohmann::json{{"scene", scene}, {"method", method}, {key, what},
                              {"iterations", n}, {"ms_per_iteration", r.msPerIteration},
                              {"rms_error_voxels", r.rmsErrorVoxels}, {"energy", r.energy},
                              {"renormalisations", r.renormalisations}};
    };

    // 5. Speed against accuracy (iso and aniso, noisy sphere and csg, error and energy after
    //    n and 2n iterations) of the renormalisation's cadence, renormEvery 1, 2, 4, 8; of the
    //    normals' cadence, normalEvery 1, 2, 4, 8; and of the renormalisation's upwind scheme
    //    at the default cadence, HJWENO5 against second-order ENO (cheaper, more
    //    dissipative). The parameters not studied in a row are the method's defaults.
    nlohmann::json cadence = nlohmann::json::array(), schemes = nlohmann::json::array();
    nlohmann::json normalCadence = nlohmann::json::array();
    for (const char* name : {"sphere", "csg"}) {
        std::ostringstream spec;
        spec << name << ",voxels=" << o.voxels << ",noise=" << o.noise << ",seed=1";
        for (const char* method : {"iso", "aniso"}) {
            for (int n : {o.iterations, 2 * o.iterations}) {
                for (int k : {1, 2, 4, 8}) {
                    Row r = runOurs(spec.str(), method, n, 0.9, kRenorm, threaded, nullptr, k);
                    r.method = std::string(method) + "/renorm-every=" + std::to_string(k);
                    show(r);
                    cadence.push_back(studyEntry(spec.str(), method, "renorm_every", k, n, r));
                }
                // How often the normals are processed (normalEvery; 1 = every iteration).
                for (int k : {1, 2, 4, 8}) {
                    Row r = runOurs(spec.str(), method, n, 0.9, kRenorm, threaded, nullptr,
                                    levelset::EvolverParams{}.renormEvery, std::nullopt, k);
                    r.method = std::string(method) + "/normal-every=" + std::to_string(k);
                    show(r);
                    normalCadence.push_back(studyEntry(spec.str(), method, "normal_every", k, n, r));
                }
                for (levelset::RenormScheme scheme :
                     {levelset::RenormScheme::Hjweno5, levelset::RenormScheme::Second}) {
                    Row r = runOurs(spec.str(), method, n, 0.9, kRenorm, threaded, nullptr,
                                    levelset::EvolverParams{}.renormEvery, scheme);
                    r.method = std::string(method) + "/renorm-scheme=" +
                               levelset::renormSchemeName(scheme);
                    show(r);
                    schemes.push_back(studyEntry(spec.str(), method, "renorm_scheme",
                                                 levelset::renormSchemeName(scheme), n, r));
                }
            }
        }
    }

    //    And on the clean anchor sphere at dt factor 1 (as the anchor race), every scheme:
    //    whether the scheme itself moves a surface that should stay put.
    for (const char* method : {"iso", "aniso"}) {
        for (levelset::RenormScheme scheme : {levelset::RenormScheme::Hjweno5,
                                              levelset::RenormScheme::Second,
                                              levelset::RenormScheme::First}) {
            Row r = runOurs(sphere, method, o.iterations, 1.0, kRenorm, threaded, nullptr,
                            levelset::EvolverParams{}.renormEvery, scheme);
            r.method = std::string(method) + "/renorm-scheme=" + levelset::renormSchemeName(scheme);
            show(r);
            schemes.push_back(studyEntry(sphere, method, "renorm_scheme",
                                         levelset::renormSchemeName(scheme), o.iterations, r));
        }
    }

    // 6. One in-place renormalisation on the noisy sphere's band (half-width 4, as iso uses):
    //    ours (OpenVDB's upwind gradient on padded leaf copies) against
    //    LevelSetTracker::normalize itself, which gives the same bits (tested); best of 5,
    //    the two alternating.
    nlohmann::json inPlace = nlohmann::json::array();
    std::ostringstream renormSummary;
    {
        std::ostringstream spec;
        spec << "sphere,voxels=" << o.voxels << ",noise=" << o.noise << ",seed=1";
        const openvdb::FloatGrid::Ptr phi = levelset::makeScene(spec.str());
        levelset::resizeBand(*phi, 4, threaded);
        levelset::RenormScratch scratch;
        for (levelset::RenormScheme scheme : {levelset::RenormScheme::Hjweno5,
                                              levelset::RenormScheme::Second,
                                              levelset::RenormScheme::First}) {
            double best[2] = {kInf, kInf};
            for (int round = 0; round < 5; ++round) {
                for (int which = 0; which < 2; ++which) {
                    const openvdb::FloatGrid::Ptr g = phi->deepCopy();
                    WallTimer t;
                    if (which == 0) levelset::renormalizeInPlaceByTracker(*g, 1, threaded, scheme);
                    else levelset::renormalizeInPlace(*g, 1, threaded, scheme, &scratch);
                    best[which] = std::min(best[which], 1e3 * t.seconds());
                }
            }
            renormSummary << std::setprecision(3) << "in-place renormalisation ("
                          << levelset::renormSchemeName(scheme) << ", " << spec.str() << ", "
                          << phi->activeVoxelCount() << " voxels): LevelSetTracker::normalize "
                          << best[0] << " ms, ours " << best[1] << " ms, " << std::setprecision(2)
                          << best[0] / best[1] << "x\n";
            inPlace.push_back({{"scene", spec.str()}, {"scheme", levelset::renormSchemeName(scheme)},
                               {"band_voxels", phi->activeVoxelCount()},
                               {"tracker_ms", best[0]}, {"ours_ms", best[1]}});
        }
    }

    const double ratio2 = ours2.msPerIteration / vdb.msPerIteration;
    const double ratio3 = ours3.msPerIteration / vdb.msPerIteration;
    const double scaling = rHi.msPerIteration / rLo.msPerIteration;
    if (!global.quiet) {
        std::cout << std::setprecision(2) << "\nmcf vs OpenVDB LevelSetFilter::meanCurvature on "
                  << sphere << ": " << ratio3 << "x its time per iteration (3 renormalisations, "
                  << "as OpenVDB), " << ratio2 << "x (" << kRenorm << ", our default); goal <= 1.5x\n"
                  << "iso, doubling the resolution: " << scaling
                  << "x the time per iteration (goal <= 4.5x; surface ~4x, volume 8x)\n"
                  << renormSummary.str();
        if (!haveItk) {
            std::cout << "ITK: not raced (" << (o.noItk ? "--no-itk" : "curvflow-itk-smooth not "
                      "found next to curvflow; build with ITK 5.2 or give --itk PATH")
                      << "); DESIGN.md quotes 68 / 64 ms per iteration on the radius-40 sphere, "
                      << "iso here: " << oursIso.msPerIteration << " ms\n";
        }
        for (const EqualError& e : equal) {
            std::cout << e.itkMethod << " vs " << e.ourMethod << " on " << e.scene << ": after "
                      << e.iterations << " iterations err " << std::setprecision(3) << e.itkErr
                      << " vs " << e.ourErr << " vox, " << std::setprecision(2)
                      << e.itkMs / e.ourMs << "x our time (goal >= 20x)";
            if (e.itkItersToOurErr > 0) {
                std::cout << "; ITK reaches our error at iteration " << e.itkItersToOurErr
                          << " in " << e.itkMsToOurErr / e.ourMs << "x our time";
            } else {
                std::cout << "; ITK does not reach our error in " << e.itkRunIterations
                          << " iterations";
            }
            if (e.ourItersToItkErr > 0) {
                std::cout << "; we reach ITK's at iteration " << e.ourItersToItkErr;
            }
            std::cout << "\n";
        }
    }
    writeFileAtomically(fs::path(o.out) / "results.csv", csvText(rows));
    manifest.addOutput(fs::path(o.out) / "results.csv");
    auto& res = manifest.results();
    res["mcf_vs_openvdb_ratio_renorm3"] = ratio3;
    res["mcf_vs_openvdb_ratio_default_renorm"] = ratio2;
    res["iso_resolution_doubling_cost"] = scaling;
    res["iso_ms_per_iteration_radius40"] = oursIso.msPerIteration;
    res["renorm_cadence"] = cadence;
    res["renorm_scheme"] = schemes;
    res["normal_every"] = normalCadence;
    res["renorm_in_place"] = inPlace;
    res["itk_available"] = haveItk;
    if (!haveItk) {
        res["itk_reason"] = o.noItk ? "--no-itk" : "curvflow-itk-smooth not found (ITK 5.2 absent at build time?)";
        res["itk_anchor_ms_per_iteration_quoted_from_design"] = 68.0;
    } else {
        res["itk_executable"] = itkExe.string();
        res["itk_iterations"] = itkIterations;
        res["race_repeats"] = o.raceRepeats;
        res["itk_aniso_conductance"] = itkConductance;
        res["itk_runs"] = itkRuns;
        nlohmann::json eq = nlohmann::json::array();
        for (const EqualError& e : equal) {
            eq.push_back({{"scene", e.scene}, {"itk_method", e.itkMethod},
                          {"our_method", e.ourMethod}, {"iterations", e.iterations},
                          {"our_rms_error_voxels", e.ourErr}, {"itk_rms_error_voxels", e.itkErr},
                          {"our_ms", e.ourMs}, {"itk_ms", e.itkMs},
                          {"itk_over_ours_ms", e.itkMs / e.ourMs},
                          {"itk_iterations_to_our_error", e.itkItersToOurErr},
                          {"itk_over_ours_ms_at_our_error",
                           e.itkItersToOurErr > 0 ? nlohmann::json(e.itkMsToOurErr / e.ourMs)
                                                  : nlohmann::json()},
                          {"our_iterations_to_itk_error", e.ourItersToItkErr}});
        }
        res["itk_equal_error"] = eq;
        writeFileAtomically(fs::path(o.out) / "itk.csv", equalErrorCsv(equal));
        manifest.addOutput(fs::path(o.out) / "itk.csv");
        const fs::path curvesCsv = fs::path(o.out) / "race_curves.csv";
        writeFileAtomically(curvesCsv, curves.str());
        manifest.addOutput(curvesCsv);
        const bool chart = runPlot("itk_race", curvesCsv, o.out);
        if (chart) {
            manifest.addOutput(fs::path(o.out) / "itk_race.png");
            manifest.addOutput(fs::path(o.out) / "itk_race.svg");
        }
        res["itk_race_chart"] = chart;
        if (!global.quiet) {
            std::cout << "race curves: " << curvesCsv.string() << "; chart: "
                      << (chart ? (fs::path(o.out) / "itk_race.png").string()
                                : std::string("(not made: python3 with matplotlib not found)"))
                      << "\n";
        }
    }
    manifest.setStatus("ok");
    manifest.write(o.out);
    return kExitOk;
}

}  // namespace

Command addBenchSmoothCommand(CLI::App& parent, const GlobalOptions& global) {
    auto o = std::make_shared<BenchOptions>();
    CLI::App* app = parent.add_subcommand(
        "smooth", "evolvers vs OpenVDB LevelSetFilter::meanCurvature and ITK's fourth-order filters");
    app->option_defaults()->always_capture_default();
    app->add_option("--voxels", o->voxels, "voxels across the noisy scenes");
    app->add_option("--noise", o->noise, "noise amplitude of the scenes (voxels)");
    app->add_option("--iterations", o->iterations, "iterations per timed run");
    app->add_option("--sphere-voxels", o->sphereVoxels, "voxels across the anchor sphere (80: radius 40)");
    app->add_option("--out", o->out, "output folder (results.csv, itk.csv, itk/, manifest.json)");
    app->add_option("--itk", o->itk,
                    "curvflow-itk-smooth to race (default: the one next to curvflow, if built)");
    app->add_flag("--no-itk", o->noItk, "do not race ITK even when curvflow-itk-smooth exists");
    app->add_option("--itk-iterations", o->itkIterations,
                    "iterations of each ITK run, measured on the way (0: 5 x --iterations)");
    app->add_option("--itk-conductance", o->itkConductance,
                    "ITK aniso NormalProcessConductance (< 0: sqrt(2) x our mu - 0.001, matched)");
    app->add_option("--race-repeats", o->raceRepeats,
                    "runs of each side of every ITK race row (ours and ITK's); the fastest is kept");
    return {app, [o, app, &global]() { return runBench(*o, *app, global); }};
}

}  // namespace curvflow::experiments
