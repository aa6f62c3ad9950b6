// SPDX-License-Identifier: Apache-2.0
/// Level-set and stability parts of `curvflow experiment convergence` (see the header).
#include "experiments/common/levelset_study.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <iomanip>
#include <limits>
#include <map>
#include <sstream>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "experiments/common/options.h"
#include "levelset/evolver.h"
#include "levelset/scenes.h"

namespace curvflow::experiments {

namespace fs = std::filesystem;
using nlohmann::json;
using openvdb::Vec3d;

namespace {

constexpr const char* kMcfTable = "levelset_mcf";
constexpr const char* kDriftTable = "levelset_drift";
constexpr const char* kEdgesTable = "levelset_edges";
constexpr const char* kStabilityTable = "stability";

/// Radius of the zones of the edge-retention measure, voxels: "near an edge" is within
/// kEdgeZoneVoxels of a sharp edge of the clean csg, "face" farther than kFaceZoneVoxels.
constexpr double kEdgeZoneVoxels = 2.0;
constexpr double kFaceZoneVoxels = 6.0;

std::vector<std::string> splitList(const std::string& s) {
    std::vector<std::string> out;
    std::stringstream in(s);
    std::string item;
    while (std::getline(in, item, ',')) {
        item.erase(0, item.find_first_not_of(" \t"));
        item.erase(item.find_last_not_of(" \t") + 1);
        out.push_back(item);
    }
    return out;
}

std::vector<double> parseNumbers(const std::string& s, const char* option, double lo) {
    std::vector<double> v;
    for (const std::string& item : splitList(s)) {
        char* end = nullptr;
        errno = 0;
        const double x = std::strtod(item.c_str(), &end);
        CF_CHECK(ConfigError, !item.empty() && end && *end == '\0' && errno == 0 &&
                                  std::isfinite(x) && x > lo,
                 option, " '", s, "': expected numbers > ", lo, " separated by commas");
        v.push_back(x);
    }
    CF_CHECK(ConfigError, !v.empty(), option, ": empty list");
    return v;
}

/// Mean distance of the zero crossing from the origin (world units).
double meanRadius(const openvdb::FloatGrid& phi) {
    const std::vector<Vec3d> pts = levelset::zeroCrossingPoints(phi);
    double sum = 0.0;
    for (const Vec3d& x : pts) sum += x.length();
    return pts.empty() ? std::nan("") : sum / double(pts.size());
}

}  // namespace

/// Distance (world units) from `p` to the nearest sharp edge of the clean csg scene
/// (levelset/scenes.h: box |x| <= 1, |y|, |z| <= 0.55 united with the z cylinder of radius
/// 0.4, |z| <= 0.9): the 12 box edges (the cylinder stays clear of them), the two convex cap
/// rims (z = +-0.9) and the two concave rims where the cylinder leaves the box (z = +-0.55).
double csgEdgeDistance(const Vec3d& p) {
    const double bx = 1.0, by = 0.55, bz = 0.55, rc = 0.4, hc = 0.9;
    double best = std::numeric_limits<double>::infinity();
    auto segment = [&](const Vec3d& a, const Vec3d& b) {
        const Vec3d ab = b - a;
        const double t = std::clamp((p - a).dot(ab) / ab.lengthSqr(), 0.0, 1.0);
        best = std::min(best, (p - (a + ab * t)).length());
    };
    for (int s = -1; s <= 1; s += 2) {
        for (int u = -1; u <= 1; u += 2) {
            segment(Vec3d(-bx, s * by, u * bz), Vec3d(bx, s * by, u * bz));  // along x
            segment(Vec3d(s * bx, -by, u * bz), Vec3d(s * bx, by, u * bz));  // along y
            segment(Vec3d(s * bx, u * by, -bz), Vec3d(s * bx, u * by, bz));  // along z
        }
    }
    const double rho = std::hypot(p[0], p[1]);
    for (double z0 : {-hc, -bz, bz, hc}) best = std::min(best, std::hypot(rho - rc, p[2] - z0));
    return best;
}

namespace {

/// How far a csg surface is from the clean shape, split by zone (voxels), and how far its
/// zero crossing sits from the true edges at the scene's crease samples.
struct EdgeMeasures {
    double faceRms = 0.0;         ///< RMS |distance to clean| on faces (> 6 voxels from edges)
    double edgeRms = 0.0;         ///< RMS |distance to clean| within 2 voxels of an edge
    double convexOffset = 0.0;    ///< mean |crease offset| at convex samples (voxels)
    double concaveOffset = 0.0;   ///< mean |crease offset| at concave samples (voxels)
    std::size_t faceSamples = 0, edgeSamples = 0;
    int missingOffsets = 0;       ///< samples without a crossing within the band (counted as 
                                  ///< the band half-width)
};

EdgeMeasures measureEdges(const openvdb::FloatGrid& phi, const levelset::SceneSpec& truth) {
    const double dx = phi.voxelSize()[0];
    EdgeMeasures m;
    double face2 = 0.0, edge2 = 0.0;
    for (const Vec3d& x : levelset::zeroCrossingPoints(phi)) {
        const double d = levelset::sceneDistance(truth, x) / dx;
        const double e = csgEdgeDistance(x) / dx;
        if (e < kEdgeZoneVoxels) {
            edge2 += d * d;
            ++m.edgeSamples;
        } else if (e > kFaceZoneVoxels) {
            face2 += d * d;
            ++m.faceSamples;
        }
    }
    m.faceRms = m.faceSamples ? std::sqrt(face2 / double(m.faceSamples)) : std::nan("");
    m.edgeRms = m.edgeSamples ? std::sqrt(edge2 / double(m.edgeSamples)) : std::nan("");
    double sum[2] = {0, 0};
    int n[2] = {0, 0};
    const double w = phi.background() / dx;
    for (const levelset::CreaseSample& c : levelset::sceneCreases(truth)) {
        double off = std::abs(levelset::creaseOffsetVoxels(phi, c));
        if (!std::isfinite(off)) {
            off = w;
            ++m.missingOffsets;
        }
        sum[c.convex ? 0 : 1] += off;
        ++n[c.convex ? 0 : 1];
    }
    m.convexOffset = n[0] ? sum[0] / n[0] : std::nan("");
    m.concaveOffset = n[1] ? sum[1] / n[1] : std::nan("");
    return m;
}

double perIteration(const levelset::RunResult& r) {
    return r.iterations > 0 ? r.seconds / r.iterations : 0.0;
}

void runMcf(TaskContext& t) {
    const json& p = t.params();
    const int voxels = p.at("voxels").get<int>();
    const double T = p.at("time").get<double>();
    levelset::EvolverParams ep;
    ep.dtFactor = p.at("dt_factor").get<double>();
    auto e = levelset::makeEvolver("mcf", levelset::makeScene("sphere,voxels=" +
                                                               std::to_string(voxels)), ep);
    const double dx = e->grid().voxelSize()[0];
    const double r0 = meanRadius(e->grid());
    const levelset::StepStats s0 = e->measure();
    const double r0Volume = std::cbrt(3.0 * s0.volume / (4.0 * M_PI));
    const double r0Area = std::sqrt(s0.area / (4.0 * M_PI));
    levelset::StopRules rules;
    rules.maxIterations = 0;
    rules.maxTime = T;
    const levelset::RunResult r = levelset::run(*e, rules);
    const double exact = std::sqrt(1.0 - 4.0 * T);
    const double rMean = meanRadius(e->grid());
    const double rVolume = std::cbrt(3.0 * r.last.volume / (4.0 * M_PI));
    const double rArea = std::sqrt(r.last.area / (4.0 * M_PI));
    t.addRow(kMcfTable, CsvRow() << voxels << dx << e->time() << r.iterations << e->dt()
                                 << exact << rMean << rVolume << rArea << (rMean - exact)
                                 << (rVolume - exact) << (rArea - exact) << (r0 - 1.0)
                                 << (r0Volume - 1.0) << (r0Area - 1.0)
                                 << std::string(levelset::runStatusName(r.status))
                                 << perIteration(r) << r.seconds);
}

void runDrift(TaskContext& t) {
    const json& p = t.params();
    const int voxels = p.at("voxels").get<int>();
    auto e = levelset::makeEvolver("iso", levelset::makeScene("sphere,voxels=" +
                                                               std::to_string(voxels)));
    const double dx = e->grid().voxelSize()[0];
    const double r0 = meanRadius(e->grid());
    levelset::StopRules rules;
    rules.maxIterations = p.at("iterations").get<int>();
    const levelset::RunResult r = levelset::run(*e, rules);
    const double r1 = meanRadius(e->grid());
    t.addRow(kDriftTable, CsvRow() << voxels << dx << r.iterations << e->time() << r0 << r1
                                   << (r1 - r0) / dx << (r1 - r0)
                                   << (r.last.volume - r.initial.volume) / r.initial.volume
                                   << std::string(levelset::runStatusName(r.status))
                                   << perIteration(r) << r.seconds);
}

void runEdges(TaskContext& t) {
    const json& p = t.params();
    const std::string method = p.at("method").get<std::string>();
    levelset::SceneSpec noisy;
    noisy.name = "csg";
    noisy.voxels = p.at("voxels").get<int>();
    noisy.noiseVoxels = p.at("noise").get<double>();
    noisy.seed = p.at("seed").get<std::uint64_t>();
    levelset::SceneSpec clean = noisy;
    clean.noiseVoxels = 0.0;
    levelset::EvolverParams ep;
    const double mu = method == "aniso" ? p.at("conductance").get<double>()
                                        : std::numeric_limits<double>::infinity();
    if (method == "aniso") ep.conductance = mu;
    const EdgeMeasures ref = measureEdges(*levelset::makeScene(clean), clean);
    auto e = levelset::makeEvolver(method, levelset::makeScene(noisy), ep);
    const EdgeMeasures before = measureEdges(e->grid(), clean);
    levelset::StopRules rules;
    rules.maxIterations = p.at("iterations").get<int>();
    const levelset::RunResult r = levelset::run(*e, rules);
    const EdgeMeasures after = measureEdges(e->grid(), clean);
    t.addRow(kEdgesTable,
             CsvRow() << method << mu << noisy.voxels << noisy.noiseVoxels << r.iterations
                      << before.faceRms << after.faceRms << ref.faceRms << before.edgeRms
                      << after.edgeRms << ref.edgeRms << before.convexOffset
                      << after.convexOffset << ref.convexOffset << after.concaveOffset
                      << ref.concaveOffset << after.missingOffsets
                      << static_cast<std::int64_t>(after.faceSamples)
                      << static_cast<std::int64_t>(after.edgeSamples)
                      << std::string(levelset::runStatusName(r.status)) << perIteration(r)
                      << r.seconds);
}

void runStability(TaskContext& t) {
    const json& p = t.params();
    const std::string method = p.at("method").get<std::string>();
    levelset::EvolverParams ep;
    ep.dtFactor = p.at("factor").get<double>();
    auto e = levelset::makeEvolver(method, levelset::makeScene(p.at("scene").get<std::string>()),
                                   ep);
    levelset::StopRules rules;
    rules.maxIterations = p.at("iterations").get<int>();
    rules.energyGrowthTolerance = p.at("energy_growth").get<double>();
    double e0 = 0.0, eMax = 0.0, eMin = 0.0, rise = 1.0, maxChange = 0.0;
    int firstRise = -1;  // first iteration whose energy exceeds the input's
    const levelset::RunResult r =
        levelset::run(*e, rules, [&](const openvdb::FloatGrid&, const levelset::StepStats& s) {
            if (s.iteration == 0) {
                e0 = eMax = eMin = s.energy;
            } else if (s.finite) {
                eMax = std::max(eMax, s.energy);
                rise = std::max(rise, s.energy / eMin);  // what run() tests, against 1 + tol
                eMin = std::min(eMin, s.energy);
                if (firstRise < 0 && s.energy > e0) firstRise = s.iteration;
                if (std::isfinite(s.maxChangeVoxels))
                    maxChange = std::max(maxChange, s.maxChangeVoxels);
            }
            return true;
        });
    const bool bounded = r.status == levelset::RunStatus::Ok;
    const double volumeChange =
        r.last.finite && r.initial.volume > 0.0
            ? (r.last.volume - r.initial.volume) / r.initial.volume
            : std::nan("");
    t.addRow(kStabilityTable,
             CsvRow() << method << p.at("scene").get<std::string>() << ep.dtFactor
                      << e->stableDt() << e->dt() << r.iterations
                      << std::string(levelset::runStatusName(r.status)) << r.reason << bounded
                      << (bounded ? -1 : r.last.iteration) << firstRise << e0
                      << (r.last.finite ? r.last.energy : std::nan("")) << eMax / e0 << rise
                      << maxChange << volumeChange << perIteration(r));
}

}  // namespace

void LevelsetStudyOptions::addTo(CLI::App& app) {
    app.add_option("--ls-resolutions", resolutions,
                   "level sets: sphere resolutions, voxels across the diameter (dx, dx/2, dx/4)")
        ->capture_default_str();
    app.add_option("--ls-time", mcfTime,
                   "level sets: simulated time T of the mean-curvature-flow runs (r^2 = 1 - 4T)")
        ->capture_default_str();
    app.add_option("--ls-dt-factor", mcfDtFactor, "level sets: dt factor of the MCF runs")
        ->capture_default_str();
    app.add_option("--ls-drift-iterations", driftIterations,
                   "level sets: isotropic-flow iterations on the clean sphere")
        ->capture_default_str();
    app.add_option("--ls-conductances", conductances,
                   "level sets: anisotropic conductances mu on the noisy csg (iso is added as "
                   "mu = infinity)")
        ->capture_default_str();
    app.add_option("--ls-edge-voxels", edgeVoxels, "level sets: csg resolution (voxels)")
        ->capture_default_str();
    app.add_option("--ls-edge-noise", edgeNoise, "level sets: csg noise amplitude (voxels)")
        ->capture_default_str();
    app.add_option("--ls-edge-seed", edgeSeed, "level sets: csg noise seed")
        ->capture_default_str();
    app.add_option("--ls-edge-iterations", edgeIterations,
                   "level sets: iterations of the edge-retention runs")
        ->capture_default_str();
    app.add_option("--stability-methods", stabilityMethods, "stability: evolvers")
        ->capture_default_str();
    app.add_option("--stability-factors", stabilityFactors,
                   "stability: dt as multiples of each evolver's stableDt()")
        ->capture_default_str();
    app.add_option("--stability-iterations", stabilityIterations,
                   "stability: iterations of each run")
        ->capture_default_str();
    app.add_option("--stability-scene", stabilityScene, "stability: the level set (scene spec)")
        ->capture_default_str();
    app.add_option("--stability-energy-growth", stabilityEnergyGrowth,
                   "stability: diverged when the energy exceeds (1 + this) x its minimum")
        ->capture_default_str();
}

std::vector<SweepTable> levelsetStudyTables() {
    return {
        {kMcfTable,
         {"voxels", "dx", "time", "iterations", "dt", "radius_exact", "radius_mean",
          "radius_volume", "radius_area", "error_mean", "error_volume", "error_area",
          "initial_error_mean", "initial_error_volume", "initial_error_area", "status", "seconds_per_iteration", "seconds"},
         {"seconds_per_iteration", "seconds"}},
        {kDriftTable,
         {"voxels", "dx", "iterations", "time", "radius_initial", "radius_final",
          "drift_voxels", "drift", "volume_change", "status", "seconds_per_iteration",
          "seconds"},
         {"seconds_per_iteration", "seconds"}},
        {kEdgesTable,
         {"method", "conductance", "voxels", "noise_voxels", "iterations", "face_rms_before",
          "face_rms", "face_rms_clean", "edge_rms_before", "edge_rms", "edge_rms_clean",
          "convex_offset_before", "convex_offset", "convex_offset_clean", "concave_offset",
          "concave_offset_clean", "missing_offsets", "face_samples", "edge_samples", "status",
          "seconds_per_iteration", "seconds"},
         {"seconds_per_iteration", "seconds"}},
        {kStabilityTable,
         {"method", "scene", "factor", "stable_dt", "dt", "iterations", "status", "reason",
          "bounded", "failed_at", "first_energy_rise", "energy_initial", "energy_final",
          "energy_max_ratio", "energy_rise", "max_change_voxels", "volume_change", "seconds_per_iteration"},
         {"seconds_per_iteration"}},
    };
}

std::vector<SweepTask> levelsetStudyTasks(const LevelsetStudyOptions& o,
                                          const std::set<std::string>& parts) {
    for (const std::string& part : parts) {
        (void)part;  // other parts ("curvature") belong to the caller
    }
    std::vector<SweepTask> tasks;
    if (parts.count("levelset")) {
        std::vector<int> res;
        for (double v : parseNumbers(o.resolutions, "--ls-resolutions", 7.999)) {
            CF_CHECK(ConfigError, v == std::floor(v) && v <= 1024, "--ls-resolutions: ", v,
                     " is not a whole number of voxels in [8, 1024]");
            res.push_back(static_cast<int>(v));
        }
        CF_CHECK(ConfigError, o.mcfTime > 0.0 && o.mcfTime < 0.125, "--ls-time ", o.mcfTime,
                 ": must be in (0, 0.125) (the sphere loses half its volume at T = 0.125 and "
                 "vanishes at 0.25)");
        CF_CHECK(ConfigError, o.mcfDtFactor > 0.0 && o.mcfDtFactor <= 1.0, "--ls-dt-factor ",
                 o.mcfDtFactor, ": must be in (0, 1] (a convergence study stays stable)");
        CF_CHECK(ConfigError, o.driftIterations >= 1, "--ls-drift-iterations must be >= 1");
        CF_CHECK(ConfigError, o.edgeVoxels >= 16, "--ls-edge-voxels must be >= 16");
        CF_CHECK(ConfigError, o.edgeNoise >= 0.0, "--ls-edge-noise must be >= 0");
        CF_CHECK(ConfigError, o.edgeSeed >= 0, "--ls-edge-seed must be >= 0");
        CF_CHECK(ConfigError, o.edgeIterations >= 1, "--ls-edge-iterations must be >= 1");
        for (int v : res) {
            tasks.push_back({"levelset mcf sphere voxels=" + std::to_string(v),
                             {{"kind", "levelset-mcf"},
                              {"voxels", v},
                              {"time", o.mcfTime},
                              {"dt_factor", o.mcfDtFactor}}});
        }
        for (int v : res) {
            tasks.push_back({"levelset iso drift sphere voxels=" + std::to_string(v),
                             {{"kind", "levelset-drift"},
                              {"voxels", v},
                              {"iterations", o.driftIterations}}});
        }
        auto edgeTask = [&](const std::string& method, double mu) {
            std::ostringstream label;
            label << "levelset " << method << " csg";
            if (method == "aniso") label << " mu=" << mu;
            json p = {{"kind", "levelset-edges"}, {"method", method},
                      {"voxels", o.edgeVoxels},   {"noise", o.edgeNoise},
                      {"seed", o.edgeSeed},       {"iterations", o.edgeIterations}};
            if (method == "aniso") p["conductance"] = mu;
            tasks.push_back({label.str(), p});
        };
        for (double mu : parseNumbers(o.conductances, "--ls-conductances", 0.0))
            edgeTask("aniso", mu);
        edgeTask("iso", 0.0);
    }
    if (parts.count("stability")) {
        const std::vector<double> factors =
            parseNumbers(o.stabilityFactors, "--stability-factors", 0.0);
        std::vector<std::string> methods = splitList(o.stabilityMethods);
        for (const std::string& m : methods) {
            CF_CHECK(ConfigError,
                     std::find(levelset::methodNames().begin(), levelset::methodNames().end(),
                               m) != levelset::methodNames().end(),
                     "--stability-methods: unknown evolver '", m,
                     "' [hint: mcf, iso, aniso, fourth]");
        }
        CF_CHECK(ConfigError, !methods.empty(), "--stability-methods: empty list");
        CF_CHECK(ConfigError, o.stabilityIterations >= 1, "--stability-iterations must be >= 1");
        CF_CHECK(ConfigError, o.stabilityEnergyGrowth > 0.0,
                 "--stability-energy-growth must be > 0");
        const std::string scene = levelset::parseSceneSpec(o.stabilityScene).toString();
        for (const std::string& m : methods) {
            for (double f : factors) {
                std::ostringstream label;
                label << "stability " << m << " dt=" << f << "x";
                tasks.push_back({label.str(),
                                 {{"kind", "stability"},
                                  {"method", m},
                                  {"factor", f},
                                  {"iterations", o.stabilityIterations},
                                  {"scene", scene},
                                  {"energy_growth", o.stabilityEnergyGrowth}}});
            }
        }
    }
    return tasks;
}

bool isLevelsetStudyTask(const SweepTask& task) {
    if (!task.params.is_object()) return false;
    const std::string kind = task.params.value("kind", std::string());
    return kind.rfind("levelset-", 0) == 0 || kind == "stability";
}

void runLevelsetStudyTask(TaskContext& t) {
    const std::string kind = t.params().value("kind", std::string());
    if (kind == "levelset-mcf") return runMcf(t);
    if (kind == "levelset-drift") return runDrift(t);
    if (kind == "levelset-edges") return runEdges(t);
    if (kind == "stability") return runStability(t);
    throw ConfigError("task '" + t.task().label + "' is not a level-set study task (kind '" +
                      kind + "')");
}

// ---- finisher ----

namespace {

std::string num(double v, int digits = 3) {
    if (std::isnan(v)) return "nan";
    if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
    std::ostringstream o;
    o << std::setprecision(digits) << v;
    return o.str();
}

/// Observed orders log(e_i / e_{i+1}) / log(dx_i / dx_{i+1}) between successive rows.
std::vector<double> observedOrders(const std::vector<double>& dx, const std::vector<double>& e) {
    std::vector<double> out;
    for (std::size_t i = 0; i + 1 < dx.size(); ++i) {
        out.push_back(std::log(std::abs(e[i]) / std::abs(e[i + 1])) / std::log(dx[i] / dx[i + 1]));
    }
    return out;
}

bool hasRows(const fs::path& csv) {
    return fs::exists(csv) && !readCsv(csv).rows.empty();
}

void addCharts(const fs::path& dir, const std::vector<std::string>& stems, Manifest& manifest) {
    for (const std::string& stem : stems) {
        for (const char* ext : {".png", ".svg"}) {
            const fs::path f = dir / (stem + ext);
            if (fs::exists(f)) manifest.addOutput(f);
        }
    }
}

/// The sphere under mean-curvature flow: error against dx and the observed orders.
/// @return false when mcf.csv has no rows
bool reportMcf(const fs::path& mcfCsv, std::ostringstream& md, json& results) {
    if (!hasRows(mcfCsv)) return false;
    const CsvTable mcf = readCsv(mcfCsv);
    std::vector<std::size_t> order(mcf.rows.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
        return mcf.number(a, "dx") > mcf.number(b, "dx");
    });
    std::vector<double> dx, eMean, eVol, eArea;
    md << "## Sphere under mean-curvature flow, r(T)^2 = 1 - 4T\n\n"
       << "| voxels | dx | T | iterations | radius (zero crossing) | error | error "
          "(volume) | error (area) | error at t=0 | s/iteration |\n"
       << "|---|---|---|---|---|---|---|---|---|---|\n";
    for (std::size_t i : order) {
        dx.push_back(mcf.number(i, "dx"));
        eMean.push_back(mcf.number(i, "error_mean"));
        eVol.push_back(mcf.number(i, "error_volume"));
        eArea.push_back(mcf.number(i, "error_area"));
        md << "| " << mcf.text(i, "voxels") << " | " << num(dx.back()) << " | "
           << num(mcf.number(i, "time")) << " | " << mcf.text(i, "iterations") << " | "
           << num(mcf.number(i, "radius_mean"), 6) << " | " << num(eMean.back()) << " | "
           << num(eVol.back()) << " | " << num(eArea.back()) << " | "
           << num(mcf.number(i, "initial_error_mean")) << " | "
           << num(mcf.number(i, "seconds_per_iteration")) << " |\n";
    }
    const auto oMean = observedOrders(dx, eMean), oVol = observedOrders(dx, eVol),
               oArea = observedOrders(dx, eArea);
    md << "\nObserved orders between successive resolutions (radius from the zero crossing "
          "/ the enclosed volume / the area):";
    for (std::size_t i = 0; i < oMean.size(); ++i) {
        md << (i ? ";" : "") << " " << num(oMean[i]) << " / " << num(oVol[i]) << " / "
           << num(oArea[i]);
    }
    md << "\n\n";
    results["levelset"]["mcf_orders_mean_radius"] = oMean;
    results["levelset"]["mcf_orders_volume_radius"] = oVol;
    results["levelset"]["mcf_orders_area_radius"] = oArea;
    results["levelset"]["mcf_errors_mean_radius"] = eMean;
    return true;
}

/// The isotropic flow's radius drift on a clean sphere. @return false when there are no rows
bool reportDrift(const fs::path& driftCsv, std::ostringstream& md, json& results) {
    if (!hasRows(driftCsv)) return false;
    const CsvTable d = readCsv(driftCsv);
    md << "## Isotropic flow on a clean sphere (radius drift)\n\n"
       << "| voxels | iterations | drift (voxels) | volume change | s/iteration |\n"
       << "|---|---|---|---|---|\n";
    json drift = json::object();
    for (std::size_t i = 0; i < d.rows.size(); ++i) {
        md << "| " << d.text(i, "voxels") << " | " << d.text(i, "iterations") << " | "
           << num(d.number(i, "drift_voxels")) << " | " << num(d.number(i, "volume_change"))
           << " | " << num(d.number(i, "seconds_per_iteration")) << " |\n";
        drift[d.text(i, "voxels")] = d.number(i, "drift_voxels");
    }
    md << "\n";
    results["levelset"]["iso_drift_voxels"] = drift;
    return true;
}

/// Edge retention on the noisy csg against the conductance. @return false without rows
bool reportEdges(const fs::path& edgesCsv, std::ostringstream& md, json& results) {
    if (!hasRows(edgesCsv)) return false;
    const CsvTable d = readCsv(edgesCsv);
    md << "## Edge retention on the noisy csg (anisotropic flow against conductance)\n\n"
       << "Distances to the clean shape in voxels; faces: > " << kFaceZoneVoxels
       << " voxels from every sharp edge, edges: within " << kEdgeZoneVoxels
       << ". Clean discretisation: faces " << num(d.number(0, "face_rms_clean"))
       << ", edges " << num(d.number(0, "edge_rms_clean")) << ", convex offset "
       << num(d.number(0, "convex_offset_clean")) << "; noisy input: faces "
       << num(d.number(0, "face_rms_before")) << ", edges "
       << num(d.number(0, "edge_rms_before")) << ".\n\n"
       << "| method | mu | face RMS | edge RMS | convex edge offset | concave edge offset "
          "| s/iteration |\n|---|---|---|---|---|---|---|\n";
    json rows = json::array();
    for (std::size_t i = 0; i < d.rows.size(); ++i) {
        md << "| " << d.text(i, "method") << " | " << d.text(i, "conductance") << " | "
           << num(d.number(i, "face_rms")) << " | " << num(d.number(i, "edge_rms")) << " | "
           << num(d.number(i, "convex_offset")) << " | "
           << num(d.number(i, "concave_offset")) << " | "
           << num(d.number(i, "seconds_per_iteration")) << " |\n";
        rows.push_back({{"method", d.text(i, "method")},
                        {"conductance", d.text(i, "conductance")},
                        {"face_rms_voxels", d.number(i, "face_rms")},
                        {"edge_rms_voxels", d.number(i, "edge_rms")},
                        {"convex_offset_voxels", d.number(i, "convex_offset")}});
    }
    md << "\n";
    results["levelset"]["edges"] = rows;
    return true;
}

/// The stability sweep (dt = factor x stableDt()) and each method's bounded range, with its
/// chart. @return false without rows
bool reportStability(const fs::path& dir, const fs::path& stabCsv, std::ostringstream& md,
                     json& results, Manifest& manifest) {
    if (!hasRows(stabCsv)) return false;
    const CsvTable s = readCsv(stabCsv);
    md << "## Stability: dt = factor x stableDt()\n\n"
       << "Energy rise: the largest ratio of the energy to its running minimum (the "
          "run is diverged when it exceeds 1 + --stability-energy-growth).\n\n"
       << "| method | factor | dt | status | reason | largest energy rise |\n"
       << "|---|---|---|---|---|---|\n";
    std::map<std::string, std::pair<double, double>> limits;  // largest ok, smallest not
    std::vector<std::string> methods;
    for (std::size_t i = 0; i < s.rows.size(); ++i) {
        const std::string m = s.text(i, "method");
        const double f = s.number(i, "factor");
        if (!limits.count(m)) {
            methods.push_back(m);
            limits[m] = {0.0, std::numeric_limits<double>::infinity()};
        }
        if (s.number(i, "bounded") > 0.5) {
            limits[m].first = std::max(limits[m].first, f);
        } else {
            limits[m].second = std::min(limits[m].second, f);
        }
        md << "| " << m << " | " << num(f) << " | " << num(s.number(i, "dt")) << " | "
           << s.text(i, "status") << " | " << s.text(i, "reason") << " | "
           << num(s.number(i, "energy_rise")) << " |\n";
    }
    md << "\n";
    for (const std::string& m : methods) {
        const auto [ok, bad] = limits[m];
        md << "- " << m << ": bounded up to " << num(ok) << " x its bound, "
           << (std::isinf(bad) ? std::string("no failure in the range")
                               : "fails from " + num(bad) + " x")
           << (bad < ok ? " (not monotone: some smaller factor failed)" : "") << "\n";
        results["stability"][m] = {{"largest_bounded_factor", ok},
                                   {"smallest_failing_factor",
                                    std::isinf(bad) ? json(nullptr) : json(bad)}};
    }
    md << "\nITK is not part of this build, so its fourth-order filters' own time-step "
          "limits are not shown beside ours.\n\n";
    if (runPlot("stability", stabCsv, dir)) {
        addCharts(dir, {"stability", "stability_speed"}, manifest);
    } else {
        md << "(no stability chart: python3 with matplotlib not found or the script "
              "failed)\n\n";
    }
    return true;
}

}  // namespace

void finishLevelsetStudy(const fs::path& dir, const json& parameters, Manifest& manifest) {
    std::ostringstream md;
    md << "# Level sets and stability\n\n";
    json& results = manifest.results();
    const fs::path mcfCsv = dir / (std::string(kMcfTable) + ".csv");
    bool any = reportMcf(mcfCsv, md, results);
    any = reportDrift(dir / (std::string(kDriftTable) + ".csv"), md, results) || any;
    any = reportEdges(dir / (std::string(kEdgesTable) + ".csv"), md, results) || any;
    if (any) {
        if (runPlot("levelset_convergence", mcfCsv, dir)) {
            addCharts(dir, {"levelset_mcf", "levelset_mcf_speed", "levelset_drift",
                            "levelset_drift_speed", "levelset_edges", "levelset_edges_speed"},
                      manifest);
        } else {
            md << "(no level-set charts: python3 with matplotlib not found or the script "
                  "failed)\n\n";
        }
    }
    any = reportStability(dir, dir / (std::string(kStabilityTable) + ".csv"), md, results,
                          manifest) || any;
    if (!any) return;
    md << "Parameters:";
    for (auto it = parameters.begin(); it != parameters.end(); ++it) {
        if (it.key().rfind("ls-", 0) == 0 || it.key().rfind("stability-", 0) == 0)
            md << " " << it.key() << "=" << (it->is_string() ? it->get<std::string>() : it->dump());
    }
    md << "\n";
    const fs::path report = dir / "levelset_report.md";
    writeFileAtomically(report, md.str());
    manifest.addOutput(report);
}

}  // namespace curvflow::experiments
