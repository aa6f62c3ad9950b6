// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/bench_probe.cc
/// @brief `curvflow bench probe`: nanoseconds per curvature probe for each named filter set,
/// on 1 and 2 threads, on Marschner–Lobb 41^3 and 161^3 and on a VDB narrow band, with
/// `teem-gprobe` timed on the same NRRD and the same points in the same run (net of its process
/// start and volume load: the time for the N points, --teem-passes times over, minus the time
/// for 1 point, per probe). Also counts the multiply-adds per probe (the arithmetic limit).
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <tuple>

#include "curvature/fields.h"
#include "curvature/kernel.h"
#include "curvature/measure.h"
#include "curvature/probe_batch.h"
#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "curvature/util/timer.h"
#include "curvature/volume_io.h"
#include "experiments/cli/commands.h"
#include "experiments/common/option_groups.h"

namespace curvflow::experiments {

namespace fs = std::filesystem;
using namespace curvflow::curvature;

namespace {

/// Multiply-adds of one Need::Hessian probe (probe.cc's count): Horner weights for the three
/// filters on three axes, the z -> y -> x contractions, the chain rule; then k1 from G.
long multiplyAdds(const FilterSet& fs, bool pureScale) {
    const long S = fs.support();
    const long weights = 3 * (static_cast<long>(fs.value.degree()) + fs.d1.degree() + fs.d2.degree()) * S;
    const long contraction = 3 * S * S * S + 6 * S * S + 10 * S;
    const long chain = pureScale ? 9 : 3 * 3 + 2 * 27;  // g = J^T g_i; H = J^T H_i J
    const long curvature = 60;  // n, P, P H P (exploiting symmetry), trace, norm, root
    return weights + contraction + chain + curvature;
}

double cpuGHz() {
    std::ifstream in("/proc/cpuinfo");
    std::string line;
    while (std::getline(in, line)) {
        if (line.rfind("cpu MHz", 0) == 0) {
            const std::size_t c = line.find(':');
            if (c != std::string::npos) return std::stod(line.substr(c + 1)) / 1000.0;
        }
    }
    return 0.0;
}

/// The narrow-band benchmark's torus SDF: R = 0.5, r = 0.25 about the z axis.
TorusSdf benchTorus() { return TorusSdf(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ(), 0.5, 0.25); }

struct Volume {
    std::string name;
    openvdb::FloatGrid::Ptr grid;
    fs::path nrrd;  // the dense NRRD Teem reads (the same samples)
    std::vector<Eigen::Vector3d> points;
};

/// Time `seconds(n points)` for the teem-gprobe command; -1 when it fails.
double runTimed(const std::string& cmd) {
    WallTimer t;
    const int rc = std::system(cmd.c_str());
    const double s = t.seconds();
    return rc == 0 ? s : -1.0;
}

struct BenchProbeOptions {
    std::string sets;
    std::size_t points = 200000;
    TimingOptions timing;
    MeasureOptions measures;
    OutputOptions output;
    std::string teem = "teem-gprobe";
    int teemPasses = 4;
};

/// --sets as a list; empty: every named set.
std::vector<std::string> filterSetsOf(const std::string& list) {
    if (list.empty()) return namedFilterSets();
    std::vector<std::string> sets;
    std::stringstream ss(list);
    for (std::string s; std::getline(ss, s, ',');) {
        if (!s.empty()) sets.push_back(s);
    }
    return sets;
}

/// teem-gprobe's -q item for the first measure asked.
std::string teemItemOf(const MeasureSet& measures) {
    switch (measures.askedList().front()) {
        case Measure::K1: return "k1";
        case Measure::K2: return "k2";
        case Measure::Mean: return "mc";
        case Measure::Gauss: return "gc";
        case Measure::Total: return "tc";
        case Measure::Value: return "v";
        case Measure::Gradient: return "gv";
        case Measure::Hessian: return "h";
        default: return "k1";
    }
}

/// The volumes: Marschner-Lobb 41^3 and 161^3 (dense) and a torus narrow band (VDB), each
/// with its random points, then each again with the points sorted by cell.
std::vector<Volume> makeVolumes(std::size_t count) {
    std::vector<Volume> volumes;
    std::mt19937 rng(1234);
    auto interior = [&](const openvdb::FloatGrid& g, int n) {
        std::vector<Eigen::Vector3d> pts(count);
        std::uniform_real_distribution<double> u(5.0, n - 6.0);
        for (auto& p : pts) {
            const openvdb::Vec3d w = g.transform().indexToWorld(openvdb::Vec3d(u(rng), u(rng), u(rng)));
            p = Eigen::Vector3d(w[0], w[1], w[2]);
        }
        return pts;
    };
    for (int n : {41, 161}) {
        Volume v;
        v.name = "ml" + std::to_string(n);
        v.grid = sampleFieldOnBox(MarschnerLobb(), n, Eigen::Vector3d::Constant(-1),
                                  Eigen::Vector3d::Constant(1));
        v.points = interior(*v.grid, n);
        volumes.push_back(std::move(v));
    }
    // torus SDF R = 0.5, r = 0.25 on [-1,1]^3 at 161^3 as a 4-voxel narrow band; points
    // on the surface +- 1 voxel (where a renderer or a flow probes)
    const double h = 2.0 / 160;
    SampleOptions band;
    band.bandWidth = 4 * h + 1e-9;
    Volume v;
    v.name = "torus161-band";
    v.grid = sampleFieldOnBox(benchTorus(), 161, Eigen::Vector3d::Constant(-1),
                              Eigen::Vector3d::Constant(1), band);
    std::uniform_real_distribution<double> ang(0, 2 * M_PI), off(-h, h);
    v.points.resize(count);
    for (auto& p : v.points) {
        const double a = ang(rng), b = ang(rng), s = 0.25 + off(rng);
        p = Eigen::Vector3d((0.5 + s * std::cos(b)) * std::cos(a),
                            (0.5 + s * std::cos(b)) * std::sin(a), s * std::sin(b));
    }
    volumes.push_back(std::move(v));
    // the same points sorted by cell (z, y, x): coherent access, as along rays or band
    // voxels; both programs re-use cached footprints and cache lines
    const std::size_t nRandom = volumes.size();
    for (std::size_t i = 0; i < nRandom; ++i) {
        Volume s = volumes[i];
        s.name += "-sorted";
        const openvdb::math::Transform& xf = s.grid->transform();
        auto key = [&](const Eigen::Vector3d& p) {
            const openvdb::Vec3d x = xf.worldToIndex(openvdb::Vec3d(p[0], p[1], p[2]));
            return std::make_tuple(std::floor(x[2]), std::floor(x[1]), std::floor(x[0]));
        };
        std::sort(s.points.begin(), s.points.end(),
                  [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return key(a) < key(b); });
        volumes.push_back(std::move(s));
    }
    return volumes;
}

/// What teem-gprobe reads for `vol`: the dense volume (the narrow band's SDF sampled at all
/// 161^3 nodes), the point list `passes` times over and its first point alone. The 1-point
/// run's time (process start, volume load, kernel setup) is subtracted from the N-point
/// run's; repeating the list makes the probing outweigh that start-up, which varies from run
/// to run.
void writeTeemInputs(Volume& vol, const fs::path& dir, int passes) {
    vol.nrrd = dir / (vol.name + ".nrrd");
    if (vol.grid->getGridClass() == openvdb::GRID_LEVEL_SET) {
        const openvdb::FloatGrid::Ptr dense = sampleFieldOnBox(
            benchTorus(), 161, Eigen::Vector3d::Constant(-1), Eigen::Vector3d::Constant(1));
        writeNrrd(vol.nrrd, *dense);
    } else {
        writeNrrd(vol.nrrd, *vol.grid);
    }
    std::vector<double> flat;
    const std::size_t n = static_cast<std::size_t>(passes);
    flat.reserve(3 * vol.points.size() * n);
    for (std::size_t k = 0; k < n; ++k) {
        for (const auto& p : vol.points) flat.insert(flat.end(), {p[0], p[1], p[2]});
    }
    NrrdWriteOptions dbl;
    dbl.type = "double";
    writeNrrdArray(dir / (vol.name + "-points.nrrd"), flat, {3, vol.points.size() * n}, dbl);
    writeNrrdArray(dir / (vol.name + "-point1.nrrd"),
                   std::vector<double>(flat.begin(), flat.begin() + 3), {3, 1}, dbl);
}

/// One (volume, filter set) of the table: ours in both point orders on 1 and 2 threads, and
/// Teem's net time per probe.
struct Timing {
    long madds = 0;
    double ns[2][2] = {{1e300, 1e300}, {1e300, 1e300}};  ///< [order][threads - 1]; 0: as given
    double teemNs = -1.0;                                 ///< -1: not timed
    std::string teemSpec;                                 ///< Teem's kernels; empty: none
    double ratio(int sorted, int t) const {
        return teemNs > 0 ? teemNs / ((t + 1) * ns[sorted][t]) : 0.0;
    }
};

Timing timeVolumeSet(const BenchProbeOptions& o, const Volume& vol, const FilterSet& fs,
                     const MeasureSet& measures, const std::string& teemItem, bool teem,
                     const fs::path& dir, Manifest& manifest) {
    Timing r;
    r.madds = multiplyAdds(fs, /*pureScale=*/true);  // boxTransform: diagonal
    std::vector<double> table(static_cast<std::size_t>(tableColumns(measures)) * vol.points.size());
    tbb::task_arena arenas[2] = {tbb::task_arena(1), tbb::task_arena(2)};
    auto timeOurs = [&](int sorted, int t) {
        WallTimer timer;
        arenas[t].execute([&] {
            measureTable(*vol.grid, fs, measures, Inside::Higher, vol.points.data(),
                         vol.points.size(), table.data(), Eigen::Vector3d(0, 0, 1), {}, 4096,
                         sorted == 1);
        });
        return timer.seconds();
    };
    // Teem: N points minus 1 point (process start, volume load, kernel setup)
    std::string teemN, teem1;
    if (teem) {
        const std::string k00 = teemKernelSpec(fs.value), k11 = teemKernelSpec(fs.d1),
                          k22 = teemKernelSpec(fs.d2);
        if (!k00.empty() && !k11.empty() && !k22.empty()) {
            r.teemSpec = k00 + "/" + k11 + "/" + k22;
            auto cmd = [&](const std::string& pts) {
                return "'" + o.teem + "' -i '" + vol.nrrd.string() + "' -k scalar -q " + teemItem +
                       " -k00 '" + k00 + "' -k11 '" + k11 + "' -k22 '" + k22 + "' -pi '" +
                       (dir / pts).string() + "' -t double -v 0 -o '" +
                       (dir / "teem-out.nrrd").string() + "' > /dev/null 2>&1";
            };
            teemN = cmd(vol.name + "-points.nrrd");
            teem1 = cmd(vol.name + "-point1.nrrd");
        }
    }
    // The repeats are interleaved: each times our four variants once and then Teem once, so
    // a slow phase of a shared machine tends to fall on both sides; each side keeps its
    // best. Repeat 0 warms caches and pages (ours only).
    double bestN = 1e300, best1 = 1e300;
    bool teemOk = !teemN.empty();
    for (int rep = 0; rep <= o.timing.repeats; ++rep) {
        for (int sorted = 0; sorted < 2; ++sorted) {
            for (int t = 0; t < 2; ++t) {
                const double sec = timeOurs(sorted, t);
                if (rep > 0) {
                    r.ns[sorted][t] = std::min(r.ns[sorted][t], 1e9 * sec / vol.points.size());
                    manifest.addPhaseSeconds("curvflow_probe", sec);
                }
            }
        }
        if (rep == 0 || !teemOk) continue;
        const double t1 = runTimed(teem1);
        const double tN = runTimed(teemN);
        if (t1 < 0 || tN < 0) {
            teemOk = false;
            continue;
        }
        best1 = std::min(best1, t1);
        bestN = std::min(bestN, tN);
        manifest.addPhaseSeconds("teem_gprobe", t1 + tN);
    }
    if (teemOk) {
        r.teemNs = 1e9 * (bestN - best1) /
                   double(vol.points.size() * std::size_t(o.teemPasses) - 1);
    }
    return r;
}

/// The line on stdout, the four CSV rows and the manifest row of one (volume, set).
void reportTiming(const Volume& vol, const std::string& setName, const FilterSet& fs,
                  const Timing& r, std::string& csv, nlohmann::json& rows) {
    std::printf("%-20s %-13s %d %5ld | %7.1f %7.1f %7.1f %7.1f | %7.1f | %5.2f %5.2f "
                "%5.2f %5.2f\n",
                vol.name.c_str(), setName.c_str(), fs.support(), r.madds, r.ns[0][0], r.ns[0][1],
                r.ns[1][0], r.ns[1][1], r.teemNs, r.ratio(0, 0), r.ratio(0, 1), r.ratio(1, 0),
                r.ratio(1, 1));
    std::fflush(stdout);
    for (int sorted = 0; sorted < 2; ++sorted) {
        for (int t = 0; t < 2; ++t) {
            char line[512];
            std::snprintf(line, sizeof line, "%s,%s,%d,%ld,%s,%d,%.2f,%.2f,%.3f,%.3f\n",
                          vol.name.c_str(), setName.c_str(), fs.support(), r.madds,
                          sorted ? "locality" : "given", t + 1, r.ns[sorted][t], r.teemNs,
                          r.ratio(sorted, t), r.madds / ((t + 1) * r.ns[sorted][t]));
            csv += line;
        }
    }
    rows.push_back({{"volume", vol.name},
                    {"set", setName},
                    {"spec", fs.spec()},
                    {"teem_kernels", r.teemSpec},
                    {"support", fs.support()},
                    {"multiply_adds_per_probe", r.madds},
                    {"ns_per_probe_1_thread", r.ns[0][0]},
                    {"ns_per_probe_2_threads", r.ns[0][1]},
                    {"ns_per_probe_1_thread_locality_order", r.ns[1][0]},
                    {"ns_per_probe_2_threads_locality_order", r.ns[1][1]},
                    {"teem_ns_per_probe", r.teemNs},
                    {"speedup_per_thread_1", r.ratio(0, 0)},
                    {"speedup_per_thread_2", r.ratio(0, 1)},
                    {"speedup_per_thread_1_locality_order", r.ratio(1, 0)},
                    {"speedup_per_thread_2_locality_order", r.ratio(1, 1)},
                    {"multiply_adds_per_ns_1_thread", r.madds / r.ns[0][0]}});
}

int runBenchProbe(const BenchProbeOptions& o, const CLI::App& app, const GlobalOptions& global) {
    const fs::path dir = o.output.path();
    makeOutputDir(dir);
    Manifest manifest("bench probe", global);
    manifest.recordOptions(app);
    const std::vector<std::string> sets = filterSetsOf(o.sets);
    const MeasureSet measures = MeasureSet::parse(o.measures.measures);
    const std::string teemItem = teemItemOf(measures);
    const bool teem = !o.timing.noTeem &&
                      std::system(("command -v '" + o.teem + "' > /dev/null 2>&1").c_str()) == 0;
    if (!o.timing.noTeem && !teem) {
        std::fprintf(stderr, "bench probe: %s not found; timing curvflow only\n", o.teem.c_str());
    }
    std::vector<Volume> volumes;
    manifest.phase("setup", [&] {
        volumes = makeVolumes(o.points);
        if (teem) {
            for (Volume& vol : volumes) writeTeemInputs(vol, dir, o.teemPasses);
        }
    });

    const double ghz = cpuGHz();
    std::string csv = "volume,set,support,multiply_adds,order,threads,ns_per_probe,"
                      "teem_ns_per_probe,speedup_per_thread,madds_per_ns\n";
    // columns: points as given / in measureTable's locality order, 1 and 2 threads;
    // x = Teem ns over curvflow ns per thread
    std::printf("%-20s %-13s %s %5s | %7s %7s %7s %7s | %7s | %5s %5s %5s %5s\n", "volume",
                "set", "S", "madds", "given1", "given2", "local1", "local2", "teem",
                "xg1", "xg2", "xl1", "xl2");
    nlohmann::json rows = nlohmann::json::array();
    for (const Volume& vol : volumes) {
        for (const std::string& setName : sets) {
            const FilterSet fs = FilterSet::fromSpec(setName);
            const Timing r = timeVolumeSet(o, vol, fs, measures, teemItem, teem, dir, manifest);
            reportTiming(vol, setName, fs, r, csv, rows);
        }
    }
    writeFileAtomically(dir / "results.csv", csv);
    manifest.addOutput(dir / "results.csv");
    manifest.results()["rows"] = rows;
    manifest.results()["points"] = o.points;
    manifest.results()["cpu_ghz"] = ghz;
    manifest.results()["teem_item"] = teemItem;
    manifest.results()["note"] =
        "ns per probe: best of repeats; teem net of process start and load (the N points "
        "teem_passes times over, minus 1 point, per probe); speedup_per_thread_2 = teem / "
        "(2 x ns at 2 threads)";
    manifest.results()["teem_passes"] = o.teemPasses;
    manifest.setStatus("ok");
    manifest.write(dir);
    if (ghz > 0) {
        std::printf("cpu %.2f GHz: scalar FMA limit ~%.1f madds/ns per core (2 FMA/cycle), "
                    "AVX2 ~%.1f\n", ghz, 2 * ghz, 8 * ghz);
    }
    return kExitOk;
}

}  // namespace

Command addBenchProbeCommand(CLI::App& parent, const GlobalOptions& global) {
    CLI::App* app = parent.add_subcommand(
        "probe", "ns per curvature probe per filter set (1 and 2 threads) against teem-gprobe "
                 "(which probes the first of --measures, as -q); best of --repeats");
    auto o = std::make_shared<BenchProbeOptions>();
    app->add_option("--sets", o->sets, "comma-separated filter sets (default: every named set)");
    app->add_option("--points,-n", o->points, "random points per volume")->check(CLI::PositiveNumber);
    o->timing.add(*app, TimingOptions::Spec().repeats(3).checkRepeats().noTeem());
    o->measures.add(*app, MeasureOptions::Spec().measures("k1"));
    o->output.add(*app, OutputOptions::Spec().out("out/bench-probe").shortNames());
    app->add_option("--teem", o->teem, "teem-gprobe executable");
    app->add_option("--teem-passes", o->teemPasses,
                    "teem-gprobe's timed run probes the point list this many times over, so "
                    "that its probing outweighs its process start and volume load")
        ->check(CLI::PositiveNumber);
    return {app, [app, o, &global]() -> int { return runBenchProbe(*o, *app, global); }};
}

}  // namespace curvflow::experiments
