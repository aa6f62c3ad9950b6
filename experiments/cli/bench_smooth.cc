// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/bench_smooth.cc
/// @brief `curvflow bench smooth`: ms per iteration, band-voxel updates per second and error
/// against the true shape, for our evolvers and, in the same run, OpenVDB 10's
/// LevelSetFilter::meanCurvature and ITK 5.2's fourth-order level-set filters (the anchors
/// of DESIGN.md; the race is described in docs/levelset.md, its results in docs/benchmarks.md).
///
/// ITK is raced through `curvflow-itk-smooth` (bench_smooth_itk.cc), looked for next to this
/// program or given by `--itk PATH`. Without the executable the output and the manifest say
/// so, and there are no ITK rows.
#include <openvdb/tools/LevelSetFilter.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <sstream>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "curvature/util/timer.h"
#include "experiments/cli/bench_smooth.h"
#include "experiments/cli/commands.h"
#include "experiments/common/option_groups.h"
#include "experiments/common/options.h"
#include "levelset/evolver.h"
#include "levelset/narrow_band.h"
#include "levelset/scenes.h"

namespace curvflow::experiments {

namespace {

namespace fs = std::filesystem;
using namespace bench_smooth;

constexpr double kInf = std::numeric_limits<double>::infinity();

struct BenchOptions {
    int voxels = 64;
    double noise = 0.5;
    int iterations = 20;
    int sphereVoxels = 80;  ///< DESIGN.md anchor: SDF sphere of radius 40 voxels
    OutputOptions output;
    std::string itk;            ///< curvflow-itk-smooth; empty: next to this program
    bool noItk = false;
    int itkIterations = 0;      ///< 0: 5 x iterations
    double itkConductance = -1; ///< < 0: matched to ours (sqrt(2) mu, see conductance note)
    int raceRepeats = 3;        ///< runs of each side of every ITK race row; the fastest is kept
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

/// One run of `curvflow bench smooth`: its phases in the order they run, and what they share
/// (the rows so far, the ITK race's runs and curves).
class SmoothBench {
public:
    SmoothBench(const BenchOptions& o, const GlobalOptions& global, Manifest& manifest);

    void anchorRace();
    void equalTimeScenes();
    void resolutionScaling();
    void fourthOrderBaseline();
    void cadenceAndSchemeStudies();
    void schemesOnTheCleanSphere();
    void inPlaceRenormalisation();
    void printSummary() const;
    void writeResults();

private:
    using Ours = std::vector<std::pair<Row, Curve>>;
    void show(const Row& r);
    std::pair<Row, Curve> runOursForItk(const std::string& spec, const char* method,
                                        std::size_t which);
    std::size_t configurations(const char* method) const;
    std::map<std::string, Ours> race(const std::string& spec,
                                     const std::vector<const char*>& methods);
    void recordRace(const std::string& spec, const std::vector<const char*>& methods,
                    std::map<std::string, Ours>& ours, std::map<std::string, ItkRun>& itk);

    const BenchOptions& o;
    const GlobalOptions& mGlobal;
    Manifest& mManifest;
    const bool mThreaded;
    const int mRenorm = levelset::EvolverParams{}.renormIterations;  // our default
    // ITK's fourth-order filters step dt = 1/(2 dim) = dx^2/6 (LevelSetFunction's curvature
    // bound), our stableDt() at factor 1: the race runs ours at that factor, so both are at
    // equal simulated time after each iteration.
    static constexpr double kItkDtFactor = 1.0;
    // ITK's normal processing (Isotropic/AnisotropicFourthOrderLevelSetImageFilter): 25
    // sub-steps of dt 0.5/dim = 1/6 voxel^2 (4.17 voxel^2 of diffusion) once per
    // MaxRefitIteration = 100 iterations, or when the interface leaves the normals' band. Ours
    // with the same schedule: 33 sub-steps of 1/8 (4.125 voxel^2), every 100th iteration or
    // after a band rebuild.
    static constexpr int kItkNormalSubsteps = 33, kItkNormalEvery = 100;
    int mItkIterations = 0;
    double mItkConductance = 0;
    fs::path mItkExe, mItkDir;
    bool mHaveItk = false;
    const std::string mSphere;  ///< the anchor scene

    std::vector<Row> mRows;
    std::vector<EqualError> mEqual;
    nlohmann::json mItkRuns = nlohmann::json::array();
    // error against our time and ITK's, per iteration (ITK's at its snapshot iterations):
    // race_curves.csv, and the chart made from it
    std::ostringstream mCurves;
    Row mVdb, mOurs2, mOurs3, mOursIso, mLow, mHigh;
    nlohmann::json mCadence = nlohmann::json::array(), mSchemes = nlohmann::json::array(),
                   mNormalCadence = nlohmann::json::array(), mInPlace = nlohmann::json::array();
    std::ostringstream mRenormSummary;
};

SmoothBench::SmoothBench(const BenchOptions& options, const GlobalOptions& global,
                         Manifest& manifest)
    : o(options),
      mGlobal(global),
      mManifest(manifest),
      mThreaded(global.effectiveThreads() > 1),
      mSphere("sphere,voxels=" + std::to_string(options.sphereVoxels)) {
    CF_CHECK(ConfigError, o.iterations >= 2, "--iterations must be >= 2");
    CF_CHECK(ConfigError, o.raceRepeats >= 1, "--race-repeats must be >= 1, got ", o.raceRepeats);
    mItkIterations = o.itkIterations > 0 ? o.itkIterations : 5 * o.iterations;
    CF_CHECK(ConfigError, mItkIterations >= o.iterations,
             "--itk-iterations must be >= --iterations (", o.iterations, "), got ", mItkIterations);
    // ITK's flux stop is exp(-|dN/dx_i|^2 / K^2) per face with K = NormalProcessConductance +
    // 0.001; ours exp(-|grad N|^2 dx^2 / (2 mu^2)): K = sqrt(2) mu matches across a crease
    // normal to one axis.
    const double mu = levelset::EvolverParams{}.conductance;
    mItkConductance = o.itkConductance >= 0 ? o.itkConductance : std::sqrt(2.0) * mu - 0.001;
    mItkExe = o.noItk ? fs::path() : findItk(o.itk);
    mHaveItk = !mItkExe.empty();
    mItkDir = o.output.path() / "itk";
    makeOutputDir(o.output.path());
    if (mHaveItk) makeOutputDir(mItkDir);
    mCurves << "scene,method,iteration,ms,rms_error_voxels\n" << std::setprecision(9);
}


void SmoothBench::show(const Row& r) {
    mRows.push_back(r);
    if (mGlobal.quiet) return;
    std::cout << std::left << std::setw(34) << r.scene << std::setw(12) << r.method << std::right
              << std::fixed << std::setprecision(1) << std::setw(9) << r.msPerIteration
              << " ms/it " << std::setprecision(2) << std::setw(6) << r.updatesPerSecond / 1e6
              << " M upd/s  err " << std::setprecision(3) << r.rmsErrorVoxels << " vox  band "
              << r.bandVoxels;
    if (std::isfinite(r.renormFraction)) {
        std::cout << "  renorm " << std::setprecision(0) << 100 * r.renormFraction << "%";
    }
    if (r.renormEvery > 0) {
        std::cout << "  E " << std::setprecision(1) << r.energy << "  renorms "
                  << r.renormalisations;
    }
    if (!r.pairedWith.empty()) {
        std::cout << "  it " << r.iterations << "  " << std::setprecision(2) << r.itkOverOursMs
                  << "x " << r.pairedWith << "'s ms/it";
    }
    std::cout << "  " << r.status << "\n";
}

/// Our run raced against ITK on `spec`, at ITK's dt (kItkDtFactor), so that iteration k of
/// both is the same simulated time, with its curve: `which` 0 the method's defaults (ITK's
/// rows are paired with it), 1 ITK's schedule, and for aniso 2 ITK's schedule with
/// second-order ENO renormalisation (iso's default scheme; aniso's default HJWENO5 keeps
/// creases better at our own schedule, docs/levelset.md).
std::pair<Row, Curve> SmoothBench::runOursForItk(const std::string& spec, const char* method,
                                                 std::size_t which) {
    Curve curve;
    Row row = which == 0
                  ? runOurs(spec, method, o.iterations, kItkDtFactor, mRenorm, mThreaded, &curve)
                  : runOurs(spec, method, o.iterations, kItkDtFactor, mRenorm, mThreaded, &curve,
                            levelset::EvolverParams{}.renormEvery,
                            which == 2 ? std::optional(levelset::RenormScheme::Second)
                                       : std::nullopt,
                            kItkNormalEvery, kItkNormalSubsteps);
    if (which == 1) row.method += "/itk-schedule";
    if (which == 2) row.method += "/itk-schedule+second";
    return std::make_pair(std::move(row), std::move(curve));
}

std::size_t SmoothBench::configurations(const char* method) const {
    return !mHaveItk ? 1 : std::string(method) == "aniso" ? 3 : 2;
}

/// Every side of the race is the fastest of --race-repeats runs (the runs compute the same
/// surfaces, only their time varies; ITK's to iteration --iterations, the timed point). The
/// repeats are interleaved: each runs all of ours on `spec` and then ITK's two filters once,
/// so a slow phase of a shared machine tends to fall on both sides instead of on one.
/// `methods`: ours to race (iso, aniso).
std::map<std::string, SmoothBench::Ours> SmoothBench::race(
    const std::string& spec, const std::vector<const char*>& methods) {
    std::map<std::string, Ours> ours;
    std::map<std::string, ItkRun> itk;
    const int repeats = mHaveItk ? o.raceRepeats : 1;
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
        if (!mHaveItk) continue;
        for (const char* filter : methods) {
            auto it = itk.find(filter);
            if (it != itk.end() && !it->second.ok) continue;  // failed: reported as such
            ItkRun run = runItk(mItkExe, spec, filter, o.iterations, mItkIterations,
                                mItkConductance, mGlobal.effectiveThreads(), mItkDir);
            if (it == itk.end()) {
                itk.emplace(filter, std::move(run));
            } else if (!run.ok || run.cumulativeMs(o.iterations) <
                                      it->second.cumulativeMs(o.iterations)) {
                it->second = std::move(run);
            }
        }
    }
    recordRace(spec, methods, ours, itk);
    return ours;
}

/// The race's rows, ITK's runs and the equal-error comparisons, and the curves.
void SmoothBench::recordRace(const std::string& spec, const std::vector<const char*>& methods,
                             std::map<std::string, Ours>& ours,
                             std::map<std::string, ItkRun>& itk) {
    for (const char* method : methods) {
        for (const auto& [row, curve] : ours[method]) show(row);
    }
    if (!mHaveItk) return;
    for (const char* filter : methods) {
        ItkRun& r = itk[filter];
        const Ours& mine = ours[filter];
        const Row& paired = mine.front().first;
        // itk/*.json holds the kept run's line (the later runs wrote the same path)
        if (r.ok && o.raceRepeats > 1) writeFileAtomically(r.json, r.info.dump() + "\n");
        nlohmann::json j{{"scene", spec}, {"filter", filter}, {"command", r.command}, {"ok", r.ok}};
        if (!r.ok) {
            j["reason"] = r.reason;
            mItkRuns.push_back(j);
            std::cout << spec << "  itk-" << filter << ": " << r.reason << "\n";
            continue;
        }
        for (const char* key : {"update_ms", "init_ms", "normals_ms", "normal_process_calls",
                                "simulated_time_voxels2", "active_layer_voxels", "layer_voxels",
                                "normal_process_conductance", "threads"}) {
            j[key] = r.info[key];
        }
        nlohmann::json errs = nlohmann::json::object();
        for (const auto& [k, err] : r.errAt) errs[std::to_string(k)] = err;
        j["rms_error_voxels_at_iteration"] = errs;
        mItkRuns.push_back(j);
        show(itkRow(r, spec, filter, o.iterations, paired));
        if (mItkIterations > o.iterations) show(itkRow(r, spec, filter, mItkIterations, paired));
        for (const auto& [row, curve] : mine) mEqual.push_back(equalError(spec, filter, row, curve, r));
        for (const auto& [k, err] : r.errAt) {
            mCurves << '"' << spec << "\",itk-" << filter << ',' << k << ',' << r.cumulativeMs(k)
                    << ',' << err << '\n';
        }
    }
    for (const char* method : methods) {
        for (const auto& [row, curve] : ours[method]) {
            for (std::size_t k = 0; k < curve.err.size(); ++k) {
                mCurves << '"' << spec << "\"," << row.method << ',' << k << ',' << curve.ms[k]
                        << ',' << curve.err[k] << '\n';
            }
        }
    }
}

/// 1. The anchor race: clean sphere of radius --sphere-voxels/2, mean-curvature flow, same
/// motion per iteration (dt = dx^2/6 on kappa); its aniso rows exist only to pair with ITK's.
void SmoothBench::anchorRace() {
    runOurs(mSphere, "mcf", 2, 1.0, 3, mThreaded);  // warm-up (page faults, TBB pool)
    mVdb = runOpenVdb(mSphere, o.iterations);
    show(mVdb);
    mOurs3 = runOurs(mSphere, "mcf", o.iterations, 1.0, 3, mThreaded);
    show(mOurs3);
    mOurs2 = runOurs(mSphere, "mcf", o.iterations, 1.0, mRenorm, mThreaded);
    show(mOurs2);
    mOursIso = race(mSphere, mHaveItk ? std::vector<const char*>{"iso", "aniso"}
                                      : std::vector<const char*>{"iso"})["iso"].front().first;
}

/// 2. Noisy sphere, torus, csg at equal simulated time: every row takes dt = dx^2/6 per
/// iteration, ITK's step (mcf's kappa-time and OpenVDB's meanCurvature's too).
void SmoothBench::equalTimeScenes() {
    for (const char* name : {"sphere", "torus", "csg"}) {
        std::ostringstream spec;
        spec << name << ",voxels=" << o.voxels << ",noise=" << o.noise << ",seed=1";
        show(runOurs(spec.str(), "mcf", o.iterations, kItkDtFactor, mRenorm, mThreaded));
        show(runOpenVdb(spec.str(), int(std::lround(o.iterations * kItkDtFactor))));
        race(spec.str(), {"iso", "aniso"});
    }
}

/// 3. Cost follows area: doubling the resolution (iso, noisy sphere).
void SmoothBench::resolutionScaling() {
    std::ostringstream lo, hi;
    lo << "sphere,voxels=" << o.voxels / 2 << ",noise=" << o.noise;
    hi << "sphere,voxels=" << o.voxels << ",noise=" << o.noise;
    mLow = runOurs(lo.str(), "iso", o.iterations, 0.9, mRenorm, mThreaded);
    show(mLow);
    mHigh = runOurs(hi.str(), "iso", o.iterations, 0.9, mRenorm, mThreaded);
    show(mHigh);
}

/// 4. The fourth-order baseline: its step is dx^4/72 (vs dx^2/6).
void SmoothBench::fourthOrderBaseline() {
    std::ostringstream f;
    f << "sphere,voxels=" << o.voxels / 2 << ",noise=" << o.noise;
    show(runOurs(f.str(), "fourth", o.iterations, 0.9, mRenorm, mThreaded));
}

/// One run of a speed-against-accuracy study, as a manifest entry: `what` names its setting.
nlohmann::json studyEntry(const std::string& scene, const char* method, const char* key,
                          const nlohmann::json& what, int n, const Row& r) {
    return nlohmann::json{{"scene", scene}, {"method", method}, {key, what},
                          {"iterations", n}, {"ms_per_iteration", r.msPerIteration},
                          {"rms_error_voxels", r.rmsErrorVoxels}, {"energy", r.energy},
                          {"renormalisations", r.renormalisations}};
}

/// 5. Speed against accuracy (iso and aniso, noisy sphere and csg, error and energy after
/// n and 2n iterations) of the renormalisation's cadence, renormEvery 1, 2, 4, 8; of the
/// normals' cadence, normalEvery 1, 2, 4, 8; and of the renormalisation's upwind scheme at
/// the default cadence, HJWENO5 against second-order ENO (cheaper, more dissipative). The
/// parameters not studied in a row are the method's defaults.
void SmoothBench::cadenceAndSchemeStudies() {
    for (const char* name : {"sphere", "csg"}) {
        std::ostringstream spec;
        spec << name << ",voxels=" << o.voxels << ",noise=" << o.noise << ",seed=1";
        for (const char* method : {"iso", "aniso"}) {
            for (int n : {o.iterations, 2 * o.iterations}) {
                for (int k : {1, 2, 4, 8}) {
                    Row r = runOurs(spec.str(), method, n, 0.9, mRenorm, mThreaded, nullptr, k);
                    r.method = std::string(method) + "/renorm-every=" + std::to_string(k);
                    show(r);
                    mCadence.push_back(studyEntry(spec.str(), method, "renorm_every", k, n, r));
                }
                for (int k : {1, 2, 4, 8}) {
                    Row r = runOurs(spec.str(), method, n, 0.9, mRenorm, mThreaded, nullptr,
                                    levelset::EvolverParams{}.renormEvery, std::nullopt, k);
                    r.method = std::string(method) + "/normal-every=" + std::to_string(k);
                    show(r);
                    mNormalCadence.push_back(studyEntry(spec.str(), method, "normal_every", k, n, r));
                }
                for (levelset::RenormScheme scheme :
                     {levelset::RenormScheme::Hjweno5, levelset::RenormScheme::Second}) {
                    Row r = runOurs(spec.str(), method, n, 0.9, mRenorm, mThreaded, nullptr,
                                    levelset::EvolverParams{}.renormEvery, scheme);
                    r.method = std::string(method) + "/renorm-scheme=" +
                               levelset::renormSchemeName(scheme);
                    show(r);
                    mSchemes.push_back(studyEntry(spec.str(), method, "renorm_scheme",
                                                  levelset::renormSchemeName(scheme), n, r));
                }
            }
        }
    }
}

/// 5b. Every renormalisation scheme on the clean anchor sphere at dt factor 1 (as the anchor
/// race): whether the scheme itself moves a surface that should stay put.
void SmoothBench::schemesOnTheCleanSphere() {
    for (const char* method : {"iso", "aniso"}) {
        for (levelset::RenormScheme scheme : {levelset::RenormScheme::Hjweno5,
                                              levelset::RenormScheme::Second,
                                              levelset::RenormScheme::First}) {
            Row r = runOurs(mSphere, method, o.iterations, 1.0, mRenorm, mThreaded, nullptr,
                            levelset::EvolverParams{}.renormEvery, scheme);
            r.method = std::string(method) + "/renorm-scheme=" + levelset::renormSchemeName(scheme);
            show(r);
            mSchemes.push_back(studyEntry(mSphere, method, "renorm_scheme",
                                          levelset::renormSchemeName(scheme), o.iterations, r));
        }
    }
}

/// 6. One in-place renormalisation on the noisy sphere's band (half-width 4, as iso uses):
/// ours (OpenVDB's upwind gradient on padded leaf copies) against LevelSetTracker::normalize
/// itself, which gives the same bits (tested); best of 5, the two alternating.
void SmoothBench::inPlaceRenormalisation() {
    std::ostringstream spec;
    spec << "sphere,voxels=" << o.voxels << ",noise=" << o.noise << ",seed=1";
    const openvdb::FloatGrid::Ptr phi = levelset::makeScene(spec.str());
    levelset::resizeBand(*phi, 4, mThreaded);
    levelset::RenormScratch scratch;
    for (levelset::RenormScheme scheme : {levelset::RenormScheme::Hjweno5,
                                          levelset::RenormScheme::Second,
                                          levelset::RenormScheme::First}) {
        double best[2] = {kInf, kInf};
        for (int round = 0; round < 5; ++round) {
            for (int which = 0; which < 2; ++which) {
                const openvdb::FloatGrid::Ptr g = phi->deepCopy();
                WallTimer t;
                if (which == 0) levelset::renormalizeInPlaceByTracker(*g, 1, mThreaded, scheme);
                else levelset::renormalizeInPlace(*g, 1, mThreaded, scheme, &scratch);
                best[which] = std::min(best[which], 1e3 * t.seconds());
            }
        }
        mRenormSummary << std::setprecision(3) << "in-place renormalisation ("
                       << levelset::renormSchemeName(scheme) << ", " << spec.str() << ", "
                       << phi->activeVoxelCount() << " voxels): LevelSetTracker::normalize "
                       << best[0] << " ms, ours " << best[1] << " ms, " << std::setprecision(2)
                       << best[0] / best[1] << "x\n";
        mInPlace.push_back({{"scene", spec.str()}, {"scheme", levelset::renormSchemeName(scheme)},
                            {"band_voxels", phi->activeVoxelCount()},
                            {"tracker_ms", best[0]}, {"ours_ms", best[1]}});
    }
}

/// The ratios against the anchors' goals and the ITK comparisons on stdout.
void SmoothBench::printSummary() const {
    if (mGlobal.quiet) return;
    const double ratio2 = mOurs2.msPerIteration / mVdb.msPerIteration;
    const double ratio3 = mOurs3.msPerIteration / mVdb.msPerIteration;
    const double scaling = mHigh.msPerIteration / mLow.msPerIteration;
    std::cout << std::setprecision(2) << "\nmcf vs OpenVDB LevelSetFilter::meanCurvature on "
              << mSphere << ": " << ratio3 << "x its time per iteration (3 renormalisations, "
              << "as OpenVDB), " << ratio2 << "x (" << mRenorm << ", our default); goal <= 1.5x\n"
              << "iso, doubling the resolution: " << scaling
              << "x the time per iteration (goal <= 4.5x; surface ~4x, volume 8x)\n"
              << mRenormSummary.str();
    if (!mHaveItk) {
        std::cout << "ITK: not raced (" << (o.noItk ? "--no-itk" : "curvflow-itk-smooth not "
                  "found next to curvflow; build with ITK 5.2 or give --itk PATH")
                  << "); DESIGN.md quotes 68 / 64 ms per iteration on the radius-40 sphere, "
                  << "iso here: " << mOursIso.msPerIteration << " ms\n";
    }
    for (const EqualError& e : mEqual) {
        std::cout << e.itkMethod << " vs " << e.ourMethod << " on " << e.scene << ": after "
                  << e.iterations << " iterations err " << std::setprecision(3) << e.itkErr
                  << " vs " << e.ourErr << " vox, " << std::setprecision(2)
                  << e.itkMs / e.ourMs << "x our time (goal >= 20x)";
        if (e.itkItersToOurErr > 0) {
            std::cout << "; ITK reaches our error at iteration " << e.itkItersToOurErr << " in "
                      << e.itkMsToOurErr / e.ourMs << "x our time";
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

/// results.csv, and with ITK itk.csv, race_curves.csv and its chart; the results in
/// manifest.json.
void SmoothBench::writeResults() {
    const fs::path out = o.output.path();
    writeFileAtomically(out / "results.csv", csvText(mRows));
    mManifest.addOutput(out / "results.csv");
    auto& res = mManifest.results();
    res["mcf_vs_openvdb_ratio_renorm3"] = mOurs3.msPerIteration / mVdb.msPerIteration;
    res["mcf_vs_openvdb_ratio_default_renorm"] = mOurs2.msPerIteration / mVdb.msPerIteration;
    res["iso_resolution_doubling_cost"] = mHigh.msPerIteration / mLow.msPerIteration;
    res["iso_ms_per_iteration_radius40"] = mOursIso.msPerIteration;
    res["renorm_cadence"] = mCadence;
    res["renorm_scheme"] = mSchemes;
    res["normal_every"] = mNormalCadence;
    res["renorm_in_place"] = mInPlace;
    res["itk_available"] = mHaveItk;
    if (!mHaveItk) {
        res["itk_reason"] = o.noItk ? "--no-itk" : "curvflow-itk-smooth not found (ITK 5.2 absent at build time?)";
        res["itk_anchor_ms_per_iteration_quoted_from_design"] = 68.0;
        return;
    }
    res["itk_executable"] = mItkExe.string();
    res["itk_iterations"] = mItkIterations;
    res["race_repeats"] = o.raceRepeats;
    res["itk_aniso_conductance"] = mItkConductance;
    res["itk_runs"] = mItkRuns;
    res["itk_equal_error"] = equalErrorJson(mEqual);
    writeFileAtomically(out / "itk.csv", equalErrorCsv(mEqual));
    mManifest.addOutput(out / "itk.csv");
    const fs::path curvesCsv = out / "race_curves.csv";
    writeFileAtomically(curvesCsv, mCurves.str());
    mManifest.addOutput(curvesCsv);
    const bool chart = runPlot("itk_race", curvesCsv, out);
    if (chart) {
        mManifest.addOutput(out / "itk_race.png");
        mManifest.addOutput(out / "itk_race.svg");
    }
    res["itk_race_chart"] = chart;
    if (!mGlobal.quiet) {
        std::cout << "race curves: " << curvesCsv.string() << "; chart: "
                  << (chart ? (out / "itk_race.png").string()
                            : std::string("(not made: python3 with matplotlib not found)"))
                  << "\n";
    }
}

int runBench(const BenchOptions& o, const CLI::App& app, const GlobalOptions& global) {
    Manifest manifest("bench smooth", global);
    manifest.recordOptions(app);
    SmoothBench bench(o, global, manifest);
    bench.anchorRace();
    bench.equalTimeScenes();
    bench.resolutionScaling();
    bench.fourthOrderBaseline();
    bench.cadenceAndSchemeStudies();
    bench.schemesOnTheCleanSphere();
    bench.inPlaceRenormalisation();
    bench.printSummary();
    bench.writeResults();
    manifest.setStatus("ok");
    manifest.write(o.output.path());
    return kExitOk;
}

}  // namespace

Command addBenchSmoothCommand(CLI::App& parent, const GlobalOptions& global) {
    auto o = std::make_shared<BenchOptions>();
    CLI::App* app = parent.add_subcommand(
        "smooth", "evolvers vs OpenVDB LevelSetFilter::meanCurvature and ITK's fourth-order "
                  "filters; --out gets results.csv, itk.csv, itk/ and manifest.json");
    app->option_defaults()->always_capture_default();
    app->add_option("--voxels", o->voxels, "voxels across the noisy scenes");
    app->add_option("--noise", o->noise, "noise amplitude of the scenes (voxels)");
    app->add_option("--iterations", o->iterations, "iterations per timed run");
    app->add_option("--sphere-voxels", o->sphereVoxels, "voxels across the anchor sphere (80: radius 40)");
    o->output.add(*app, OutputOptions::Spec().out("out/bench-smooth"));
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
