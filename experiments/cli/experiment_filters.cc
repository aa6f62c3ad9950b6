// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/experiment_filters.cc
/// @brief `curvflow experiment filters`: the paper's search for the best 4-sample filter set
/// (Sec. 4, Fig. 3). Every value / first / second-derivative triple the design solver makes
/// on 4-sample support (D in {0, 1, 2}, C^M in {0..3}, k-EF in {1..4}; identical kernels
/// merged), plus the named filter sets, renders Marschner–Lobb from straight above
/// (orthographic, unshaded, mean curvature through one diverging colormap) and is scored by
/// the RMS and maximum difference between the rendered mean curvature and the exact mean
/// curvature of the field's level set through each hit point, and timed in ns per probe.
///
/// The volume: Marschner–Lobb sampled n^3 on [-1,1]^3 (node-centred, spacing 2/(n-1)), with
/// an apron of 4 more analytic samples on every side so that no filter (support up to 8)
/// reaches past the data at the box's faces: every pixel of [-1,1]^2 is scored the same way
/// for every filter. The 0.5 isosurface is the height field
/// z = (2/pi) asin(a cos(2 pi fM cos(pi r/2))), so every ray from above hits it once.
#include <algorithm>
#include <cmath>
#include <iomanip>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <set>
#include <sstream>

#include "curvature/fields.h"
#include "curvature/filter_design.h"
#include "curvature/geometry.h"
#include "curvature/kernel.h"
#include "curvature/kernel_properties.h"
#include "curvature/measure.h"
#include "curvature/probe.h"
#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "curvature/util/timer.h"
#include "experiments/cli/commands.h"
#include "experiments/common/montage.h"
#include "experiments/common/option_groups.h"
#include "experiments/common/options.h"
#include "experiments/common/sweep.h"
#include "render/image_io.h"
#include "render/render.h"

namespace curvflow::experiments {

namespace fs = std::filesystem;
using curvature::FilterSet;
using curvature::Kernel1D;

namespace {

constexpr int kSupport = 4;       // the paper's search: 4-sample filters
constexpr int kApronVoxels = 4;   // widest probe radius (support 8)
constexpr double kIso = 0.5;

struct FiltersOptions {
    int resolution = 41;
    FrameOptions frame;                // --size, --color-max (0: from the exact curvature)
    TimingOptions timing;              // --repeats
    OutputOptions output;
    std::vector<std::string> sets;     // named sets or custom triples; empty: all named sets
    std::vector<std::string> triples;  // "0,3,3/1,2,2/2,0,2"
    bool nonInterpolating = false;
    bool noNamed = false, noDesigned = false;
    int probePoints = 20000;
};

// ---- the designed filters ------------------------------------------------------------------

/// One distinct designed kernel and every request that produced it.
struct DesignedKernel {
    std::string request;               ///< the representative "D,C,A" ("0,3,3")
    std::vector<std::string> aliases;  ///< every "D,C,A" giving the same kernel (incl. request)
    Kernel1D kernel;
};

std::string designSpec(const std::string& request) { return "design:" + request + ",4"; }

/// The spec with the degree the solver found written out (no degree search when parsed).
std::string designSpec(const DesignedKernel& k) {
    return designSpec(k.request) + "," + std::to_string(k.kernel.degree());
}

/// The requests of one list, before merging.
struct DesignList {
    int feasible = 0, requested = 0;
    std::vector<DesignedKernel> kernels;
};

std::string dca(char d, int c, int a) {
    std::ostringstream o;
    o << d << ',' << c << ',' << a;
    return o.str();
}

/// Same function: values at 4 * 97 points across the support agree to 1e-9 (relative).
bool sameKernel(const Kernel1D& a, const Kernel1D& b) {
    if (a.support() != b.support() || a.derivativeOrder() != b.derivativeOrder()) return false;
    double scale = 0.0, diff = 0.0;
    const int n = 97 * a.support();
    for (int i = 0; i < n; ++i) {
        const double x = -0.5 * a.support() + (i + 0.37) / 97.0;
        scale = std::max({scale, std::abs(a(x)), std::abs(b(x))});
        diff = std::max(diff, std::abs(a(x) - b(x)));
    }
    return diff <= 1e-9 * std::max(scale, 1e-300);
}

/// Rank of a request among equal kernels: interpolating first, then accuracy, continuity.
std::tuple<int, int, int> strength(const std::string& request) {
    return {request[0] != 'n', request[4] - '0', request[2] - '0'};
}

/// Every feasible 4-sample request of derivative `d` ('n' non-interpolating value, '0'
/// interpolating value, '1', '2'), C in 0..3, A in 1..4, identical kernels merged. Cached:
/// the solver is deterministic.
const DesignList& designList(char d) {
    static std::mutex mutex;
    static std::map<char, DesignList> cache;
    std::lock_guard<std::mutex> lock(mutex);
    auto it = cache.find(d);
    if (it != cache.end()) return it->second;
    DesignList list;
    for (int c = 0; c <= 3; ++c) {
        for (int a = 1; a <= 4; ++a) {
            curvature::FilterDesignSpec spec;
            spec.derivative = d == 'n' ? 0 : d - '0';
            spec.interpolating = d == '0';
            spec.continuity = c;
            spec.accuracy = a;
            spec.support = kSupport;
            spec.degree = -1;
            ++list.requested;
            const curvature::FilterDesignResult r = curvature::designFilter(spec);
            if (!r.ok()) continue;
            ++list.feasible;
            const std::string req = dca(d, c, a);
            const Kernel1D& k = r.kernel;
            auto same = std::find_if(list.kernels.begin(), list.kernels.end(),
                                     [&](const DesignedKernel& e) { return sameKernel(e.kernel, k); });
            if (same == list.kernels.end()) {
                list.kernels.push_back({req, {req}, k});
            } else {
                same->aliases.push_back(req);
                if (strength(req) > strength(same->request)) {
                    same->request = req;
                    same->kernel = k;
                }
            }
        }
    }
    return cache.emplace(d, std::move(list)).first->second;
}

/// Value-filter list: interpolating ones, and (optionally) the non-interpolating ones that
/// differ from every interpolating one.
std::vector<DesignedKernel> valueKernels(bool nonInterpolating) {
    std::vector<DesignedKernel> out = designList('0').kernels;
    if (!nonInterpolating) return out;
    for (const DesignedKernel& k : designList('n').kernels) {
        auto same = std::find_if(out.begin(), out.end(),
                                 [&](const DesignedKernel& e) { return sameKernel(e.kernel, k.kernel); });
        if (same == out.end()) {
            out.push_back(k);
        } else {
            same->aliases.insert(same->aliases.end(), k.aliases.begin(), k.aliases.end());
        }
    }
    return out;
}

std::string joinAliases(const std::vector<std::string>& v) {
    std::string s;
    for (const std::string& a : v) s += (s.empty() ? "" : " ") + a;
    return s;
}

/// The designed requests (with aliases) equal to kernel `k` of derivative `d`; empty if none.
std::string aliasesOf(const Kernel1D& k, int d) {
    const std::vector<DesignedKernel> list =
        d == 0 ? valueKernels(true) : designList(static_cast<char>('0' + d)).kernels;
    for (const DesignedKernel& e : list)
        if (sameKernel(e.kernel, k)) return joinAliases(e.aliases);
    return {};
}

// ---- the volume and the exact surface ----------------------------------------------------------

/// Marschner–Lobb n^3 on [-1,1]^3 plus the apron; one per resolution, built once.
const openvdb::FloatGrid& mlVolume(int n) {
    static std::mutex mutex;
    static std::map<int, openvdb::FloatGrid::Ptr> cache;
    std::lock_guard<std::mutex> lock(mutex);
    auto it = cache.find(n);
    if (it != cache.end()) return *it->second;
    const openvdb::math::Transform::Ptr xf =
        curvature::boxTransform(n, Eigen::Vector3d::Constant(-1), Eigen::Vector3d::Constant(1));
    const openvdb::CoordBBox box(openvdb::Coord(-kApronVoxels),
                                 openvdb::Coord(n - 1 + kApronVoxels));
    curvature::SampleOptions so;
    so.gridName = "marschner-lobb";
    openvdb::FloatGrid::Ptr g = curvature::sampleField(curvature::MarschnerLobb(), *xf, box, so);
    return *cache.emplace(n, g).first->second;
}

/// Height of the ML 0.5 isosurface over (x, y) (fM = 6, alpha = 0.25).
double mlSurfaceZ(double x, double y) {
    const double r = std::sqrt(x * x + y * y);
    return (2.0 / M_PI) * std::asin(0.25 * std::cos(2.0 * M_PI * 6.0 * std::cos(M_PI * r / 2.0)));
}

double exactMean(const Eigen::Vector3d& p) {
    const curvature::FieldSample s = curvature::MarschnerLobb().eval(p);
    return curvature::curvatureFromDerivatives(s.gradient, s.hessian, curvature::Inside::Higher).mean();
}

render::Camera topCamera(const Eigen::Vector2i& size) {
    // the whole [-1,1]^2 across the frame's width (and height, for a square frame); +y up
    return render::Camera::orthographic(Eigen::Vector3d(0, 0, 3), Eigen::Vector3d::Zero(),
                                        Eigen::Vector3d::UnitY(), 2.0, size);
}

/// The colormap's half range: the 75th percentile of |exact mean curvature| on the true
/// surface at the pixel centres (the same for every task of a sweep).
double autoColorMax(const Eigen::Vector2i& size) {
    const render::Camera cam = topCamera(size);
    std::vector<double> v;
    for (int y = 0; y < size.y(); ++y) {
        for (int x = 0; x < size.x(); ++x) {
            const render::Ray ray = cam.pixelRay(x, y);
            const Eigen::Vector3d o = ray.origin;
            v.push_back(std::abs(exactMean(Eigen::Vector3d(o.x(), o.y(), mlSurfaceZ(o.x(), o.y())))));
        }
    }
    std::sort(v.begin(), v.end());
    return v[static_cast<std::size_t>(0.75 * (v.size() - 1))];
}

/// Fixed, seeded probe points: uniform over [-1,1]^2, within one voxel of the isosurface.
std::vector<Eigen::Vector3d> timingPoints(int count, int n) {
    std::mt19937 rng(20031019);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    const double h = 2.0 / (n - 1);
    std::vector<Eigen::Vector3d> pts(count);
    for (auto& p : pts) {
        const double x = u(rng), y = u(rng), dz = h * u(rng);
        p = Eigen::Vector3d(x, y, mlSurfaceZ(x, y) + dz);
    }
    return pts;
}

// ---- one task -----------------------------------------------------------------------------------

const std::vector<std::string> kColumns = {
    "label",      "kind",       "value_spec", "d1_spec",    "d2_spec",    "value_D",
    "value_C",    "value_A",    "d1_D",       "d1_C",       "d1_A",       "d2_D",
    "d2_C",       "d2_A",       "value_degree", "d1_degree", "d2_degree", "support",
    "value_requests", "d1_requests", "d2_requests", "rms_error", "max_error", "hits",
    "pixels",     "image",      "ns_per_probe"};

struct Scores {
    double rms = 0.0, maxError = 0.0;
    long hits = 0, pixels = 0;
};

void runTask(TaskContext& t, const FiltersOptions& o, const GlobalOptions& global, double colorMax) {
    const nlohmann::json& p = t.params();
    const FilterSet fs = FilterSet::fromSpec(p.at("filters").get<std::string>());
    const openvdb::FloatGrid& grid = mlVolume(o.resolution);
    const Eigen::Vector2i size = o.frame.imageSize();

    render::RenderSettings rs;
    rs.camera = topCamera(size);
    rs.mode = render::Mode::Surface;
    rs.iso = kIso;
    rs.filters = fs;
    rs.inside = curvature::Inside::Higher;  // ML is dense (high) below its 0.5 isosurface
    rs.transfer = render::TransferFunction::colorBy(curvature::Measure::Mean, -colorMax, colorMax,
                                                    "diverging");
    rs.shading = render::Shading::None;
    rs.aovs = {"mean", "depth"};
    rs.threads = global.effectiveThreads();
    const render::Image img = render::render(grid, rs);

    const int a = img.channelIndex("A"), m = img.channelIndex("mean"), dep = img.channelIndex("depth");
    Scores s;
    double sum2 = 0.0;
    for (int y = 0; y < img.height(); ++y) {
        for (int x = 0; x < img.width(); ++x) {
            ++s.pixels;
            if (img.at(a, x, y) <= 0.0f) continue;
            const render::Ray ray = rs.camera.pixelRay(x, y);
            const Eigen::Vector3d hit = ray.at(double(img.at(dep, x, y)));
            const double e = double(img.at(m, x, y)) - exactMean(hit);
            sum2 += e * e;
            s.maxError = std::max(s.maxError, std::abs(e));
            ++s.hits;
        }
    }
    s.rms = s.hits > 0 ? std::sqrt(sum2 / s.hits) : std::nan("");

    // frame: PNG to look at, RGBA EXR for the finisher's montage
    render::Image rgba(img.width(), img.height(), {"R", "G", "B", "A"});
    for (int c = 0; c < 4; ++c) rgba.channel(c) = img.channel(c);
    render::writePng(t.dir() / "mean.png", img);
    render::writeExr(t.dir() / "mean.exr", rgba);

    // ns per probe: Hessian probe + mean curvature, one thread, best of `repeats`
    const std::vector<Eigen::Vector3d> pts = timingPoints(o.probePoints, o.resolution);
    curvature::Probe probe(grid, fs);
    double best = 1e300, sink = 0.0;
    for (int r = 0; r <= o.timing.repeats; ++r) {  // r = 0 warms caches
        WallTimer timer;
        probe.visit([&](auto& pr) {
            for (const Eigen::Vector3d& x : pts) {
                const curvature::Sample smp = pr.atWorld(x, curvature::Need::Hessian);
                sink += curvature::curvatureFromDerivatives(smp.gradient, smp.hessian,
                                                            curvature::Inside::Higher)
                            .mean();
            }
        });
        if (r > 0) best = std::min(best, timer.seconds());
    }
    volatile double keep = sink;
    (void)keep;
    const double ns = 1e9 * best / std::max(1, o.probePoints);

    auto props = [](const Kernel1D& k) { return curvature::computeProperties(k); };
    const auto pv = props(fs.value), p1 = props(fs.d1), p2 = props(fs.d2);
    auto cont = [](int c) { return c < 0 ? std::string("n") : std::to_string(c); };
    CsvRow row;
    row << t.task().label << p.at("kind").get<std::string>() << fs.value.spec() << fs.d1.spec()
        << fs.d2.spec() << std::string(pv.interpolating ? "0" : "n") << cont(pv.continuity)
        << pv.accuracy << 1 << cont(p1.continuity) << p1.accuracy << 2 << cont(p2.continuity)
        << p2.accuracy << fs.value.degree() << fs.d1.degree() << fs.d2.degree() << fs.support()
        << aliasesOf(fs.value, 0) << aliasesOf(fs.d1, 1) << aliasesOf(fs.d2, 2)
        << s.rms << s.maxError << s.hits << s.pixels << t.relative("mean.png") << ns;
    t.addRow("filters", row);
}

// ---- the task list ------------------------------------------------------------------------------

std::vector<SweepTask> makeTasks(const FiltersOptions& o) {
    std::vector<SweepTask> tasks;
    auto add = [&](const std::string& label, const std::string& kind, const std::string& filters,
                   bool check) {
        if (check) FilterSet::fromSpec(filters);  // a bad --sets/--triples: ConfigError now
        for (const SweepTask& t : tasks)
            CF_CHECK(ConfigError, t.label != label, "experiment filters: '", label, "' given twice");
        tasks.push_back({label, {{"kind", kind}, {"filters", filters}}});
    };
    const bool explicitList = !o.sets.empty() || !o.triples.empty();
    if (explicitList) {
        for (const std::string& s : o.sets) add(s, "named", s, true);
        for (const std::string& tr : o.triples) {
            std::vector<std::string> parts;
            std::stringstream ss(tr);
            for (std::string x; std::getline(ss, x, '/');) parts.push_back(x);
            CF_CHECK(ConfigError, parts.size() == 3, "--triples '", tr,
                     "': expected V/D1/D2 of D,C,A requests, e.g. 0,3,3/1,2,2/2,0,2");
            add(tr, "design",
                designSpec(parts[0]) + "/" + designSpec(parts[1]) + "/" + designSpec(parts[2]), true);
        }
        return tasks;
    }
    if (!o.noNamed)
        for (const std::string& s : curvature::namedFilterSets()) add(s, "named", s, false);
    if (!o.noDesigned) {
        for (const DesignedKernel& v : valueKernels(o.nonInterpolating))
            for (const DesignedKernel& d1 : designList('1').kernels)
                for (const DesignedKernel& d2 : designList('2').kernels)
                    add(v.request + "/" + d1.request + "/" + d2.request, "design",
                        designSpec(v) + "/" + designSpec(d1) + "/" + designSpec(d2), false);
    }
    return tasks;
}

// ---- the finisher -------------------------------------------------------------------------------

/// A sweep parameter as text (sweepParameters keeps option values as strings).
std::string param(const nlohmann::json& p, const std::string& key, const std::string& dflt) {
    if (!p.contains(key)) return dflt;
    const nlohmann::json& v = p.at(key);
    if (v.is_string()) return v.get<std::string>();
    return v.dump();
}
/// A flag parameter: given ("true", "1") or not ("", "0", "false").
bool flagParam(const nlohmann::json& p, const std::string& key) {
    const std::string v = param(p, key, "");
    return !(v.empty() || v == "0" || v == "false");
}
bool listParamEmpty(const nlohmann::json& p, const std::string& key) {
    if (!p.contains(key)) return true;
    const nlohmann::json& v = p.at(key);
    return v.is_null() || (v.is_array() && v.empty()) ||
           (v.is_string() && (v.get<std::string>().empty() || v.get<std::string>() == "[]"));
}

std::string fmt(double v, int digits = 4) {
    std::ostringstream o;
    o << std::setprecision(digits) << v;
    return o.str();
}

/// filters.csv ranked by RMS error, with the Pareto front in (ns per probe, RMS error): the
/// tasks no other task matches in both and beats in one.
struct Ranking {
    std::size_t n = 0;
    std::vector<std::size_t> order;  ///< task rows, best RMS first
    std::vector<int> rank;           ///< of each row, 1 = best
    std::vector<bool> pareto;
    std::vector<std::size_t> named;  ///< the rows of named sets, in table order
};

Ranking rankTasks(const CsvTable& t, const std::function<double(std::size_t)>& rms) {
    Ranking k;
    k.n = t.rows.size();
    const std::size_t n = k.n;
    k.order.resize(n);
    for (std::size_t i = 0; i < n; ++i) k.order[i] = i;
    std::stable_sort(k.order.begin(), k.order.end(),
                     [&](std::size_t a, std::size_t b) { return rms(a) < rms(b); });
    k.rank.resize(n);
    for (std::size_t r = 0; r < n; ++r) k.rank[k.order[r]] = static_cast<int>(r) + 1;
    k.pareto.assign(n, true);
    for (std::size_t i = 0; i < n; ++i) {
        for (std::size_t j = 0; j < n && k.pareto[i]; ++j) {
            const double ti = t.number(i, "ns_per_probe"), tj = t.number(j, "ns_per_probe");
            if (j != i && tj <= ti && rms(j) <= rms(i) && (tj < ti || rms(j) < rms(i))) k.pareto[i] = false;
        }
    }
    for (std::size_t i = 0; i < n; ++i)
        if (t.text(i, "kind") == "named") k.named.push_back(i);
    return k;
}

void writeRanking(const fs::path& dir, const CsvTable& t, const Ranking& k, Manifest& manifest) {
    std::ostringstream c;
    c << "task,label,rank,pareto\n";
    for (std::size_t i = 0; i < k.n; ++i) {
        CsvRow r;
        r << t.text(i, "task") << t.text(i, "label") << k.rank[i] << bool(k.pareto[i]);
        for (std::size_t j = 0; j < r.cells().size(); ++j) c << (j ? "," : "") << r.cells()[j];
        c << "\n";
    }
    writeFileAtomically(dir / "ranking.csv", c.str());
    manifest.addOutput(dir / "ranking.csv");
}

/// montage.png: the best row above the worst row (labels: rank and RMS); montage-named.png:
/// the named sets side by side. @return the frames per row of montage.png
std::size_t writeMontages(const fs::path& dir, const CsvTable& t, const Ranking& k,
                          const std::function<double(std::size_t)>& rms, Manifest& manifest) {
    auto frameOf = [&](std::size_t i) {
        fs::path png = dir / t.text(i, "image");
        return render::readExr(png.replace_extension(".exr"));
    };
    const std::size_t n = k.n;
    const std::size_t perRow = std::min<std::size_t>(6, (n + 1) / 2);
    std::vector<render::Image> frames;
    std::vector<std::string> labels;
    for (std::size_t r = 0; r < perRow; ++r) {
        frames.push_back(frameOf(k.order[r]));
        labels.push_back(std::to_string(r + 1) + " " + fmt(rms(k.order[r]), 3));
    }
    for (std::size_t r = n - perRow; r < n; ++r) {
        frames.push_back(frameOf(k.order[r]));
        labels.push_back(std::to_string(r + 1) + " " + fmt(rms(k.order[r]), 3));
    }
    render::writePng(dir / "montage.png", montage(frames, static_cast<int>(perRow), labels));
    manifest.addOutput(dir / "montage.png");
    if (!k.named.empty()) {
        std::vector<render::Image> nf;
        std::vector<std::string> nl;
        for (std::size_t i : k.named) {
            nf.push_back(frameOf(i));
            nl.push_back(std::to_string(k.rank[i]) + " " + fmt(rms(i), 3));
        }
        render::writePng(dir / "montage-named.png",
                         montage(nf, std::min<int>(4, static_cast<int>(nf.size())), nl));
        manifest.addOutput(dir / "montage-named.png");
    }
    return perRow;
}

/// report.md: the winner, the best 10, the named sets, the Pareto front and the worst 5.
void writeReport(const fs::path& dir, const nlohmann::json& parameters, const CsvTable& t,
                 const Ranking& k, const std::function<double(std::size_t)>& rms,
                 std::size_t perRow, bool chart, Manifest& manifest) {
    const std::size_t n = k.n;
    const auto& order = k.order;
    std::ostringstream rep;
    const std::size_t w = order[0];
    std::size_t nDesign = 0;
    for (std::size_t i = 0; i < n; ++i) nDesign += t.text(i, "kind") == "design";
    auto line = [&](std::size_t i) {
        std::ostringstream l;
        l << "| " << k.rank[i] << " | `" << t.text(i, "label") << "` | `" << t.text(i, "value_spec")
          << "` / `" << t.text(i, "d1_spec") << "` / `" << t.text(i, "d2_spec") << "` | "
          << t.text(i, "value_D") << "-D C" << t.text(i, "value_C") << " " << t.text(i, "value_A")
          << "-EF / C" << t.text(i, "d1_C") << " " << t.text(i, "d1_A") << "-EF / C"
          << t.text(i, "d2_C") << " " << t.text(i, "d2_A") << "-EF | " << t.text(i, "support")
          << " | " << fmt(rms(i)) << " | " << fmt(t.number(i, "max_error")) << " | "
          << fmt(t.number(i, "ns_per_probe"), 3) << " | " << (k.pareto[i] ? "yes" : "") << " |\n";
        return l.str();
    };
    const std::string head =
        "| rank | task | value / d1 / d2 | D C A (from the tables) | S | RMS | max | ns/probe | "
        "Pareto |\n|---|---|---|---|---|---|---|---|---|\n";
    rep << "# curvflow experiment filters\n\n"
        << "Marschner–Lobb " << param(parameters, "resolution", "41") << "^3 (0.5 isosurface), "
        << param(parameters, "size", "128x128")
        << " orthographic, unshaded mean-curvature images from +z. " << n << " tasks: " << nDesign
        << " designed 4-sample triples, " << (n - nDesign) << " named sets. Error = rendered "
        << "mean curvature minus the exact mean curvature of the level set through each hit "
           "point, over the hit pixels (1/world units).\n\n";
    if (nDesign > 0 && listParamEmpty(parameters, "sets") && listParamEmpty(parameters, "triples")) {
        const bool ni = flagParam(parameters, "non-interpolating");
        const DesignList &l0 = designList('0'), &l1 = designList('1'), &l2 = designList('2');
        rep << "Designed lists (S = 4, C 0..3, A 1..4; feasible requests -> distinct kernels): "
            << "interpolating value " << l0.feasible << " -> " << l0.kernels.size();
        if (ni) rep << ", with the non-interpolating ones " << valueKernels(true).size();
        rep << ", first derivative " << l1.feasible << " -> " << l1.kernels.size()
            << ", second derivative " << l2.feasible << " -> " << l2.kernels.size() << ".\n\n";
    }
    rep << "**Winner**: `" << t.text(w, "label") << "` (" << t.text(w, "value_spec") << " / "
        << t.text(w, "d1_spec") << " / " << t.text(w, "d2_spec") << "), RMS " << fmt(rms(w))
        << ", max " << fmt(t.number(w, "max_error")) << ".";
    for (std::size_t r = 0; r < n; ++r) {
        const std::size_t i = order[r];
        if (t.number(i, "support") != kSupport) continue;
        if (i != w) {
            rep << " Best on 4-sample support: `" << t.text(i, "label") << "` (rank " << r + 1
                << "), RMS " << fmt(rms(i)) << ".";
        }
        break;
    }
    rep << "\n\n## Best 10\n\n" << head;
    for (std::size_t r = 0; r < std::min<std::size_t>(10, n); ++r) rep << line(order[r]);
    rep << "\n## Named sets\n\n" << head;
    for (std::size_t i : k.named) rep << line(i);
    rep << "\n## Pareto front (ns per probe against RMS)\n\n" << head;
    for (std::size_t r = 0; r < n; ++r)
        if (k.pareto[order[r]]) rep << line(order[r]);
    rep << "\n## Worst 5\n\n" << head;
    for (std::size_t r = n > 5 ? n - 5 : 0; r < n; ++r) rep << line(order[r]);
    rep << "\nFiles: `filters.csv` (one row per task), `ranking.csv` (rank, Pareto flag), "
           "`montage.png` (top row best " << perRow << ", bottom row worst " << perRow
        << ", labelled rank and RMS), `montage-named.png` (the named sets in table order), "
        << (chart ? "`filters.png`/`.svg` (RMS against ns per probe, Pareto front marked), " : "")
        << "`tasks/NNNN/mean.png`.\n";
    writeFileAtomically(dir / "report.md", rep.str());
    manifest.addOutput(dir / "report.md");
}

void finishFilters(const fs::path& dir, const nlohmann::json& parameters, Manifest& manifest) {
    const CsvTable t = readCsv(dir / "filters.csv");
    CF_CHECK(IoError, !t.rows.empty(), (dir / "filters.csv").string(), ": no rows");
    const std::function<double(std::size_t)> rms = [&](std::size_t i) {
        const double v = t.number(i, "rms_error");
        return std::isfinite(v) ? v : 1e300;
    };
    const Ranking k = rankTasks(t, rms);
    writeRanking(dir, t, k, manifest);
    const std::size_t perRow = writeMontages(dir, t, k, rms, manifest);
    const bool chart = runPlot("filters", dir / "filters.csv", dir);
    if (chart) {
        manifest.addOutput(dir / "filters.png");
        manifest.addOutput(dir / "filters.svg");
    }
    writeReport(dir, parameters, t, k, rms, perRow, chart, manifest);
    const std::size_t w = k.order[0];
    manifest.results()["winner"] = t.text(w, "label");
    manifest.results()["winner_rms"] = rms(w);
    for (std::size_t i : k.named) {
        manifest.results()["rank_" + t.text(i, "label")] = k.rank[i];
    }
    manifest.results()["tasks"] = k.n;
}

}  // namespace

Command addFiltersExperiment(CLI::App& experiment, const GlobalOptions& global) {
    auto opts = std::make_shared<FiltersOptions>();
    auto shard = std::make_shared<ShardOptions>();
    CLI::App* app = experiment.add_subcommand(
        "filters", "every 4-sample filter triple and the named sets on Marschner–Lobb (Fig. 3): "
                   "colour is mean curvature, -c .. c 1/world for c = --color-max (0: the 75th "
                   "percentile of the exact |mean curvature| over the frame); ns per probe: "
                   "the best of --repeats");
    app->add_option("--resolution", opts->resolution, "Marschner–Lobb samples per axis (odd, >= 9)")
        ->capture_default_str();
    opts->frame.add(*app, FrameOptions::Spec().size("128x128").colorMax(0.0));
    app->add_option("--sets", opts->sets,
                    "only these filter sets (named or v/d1/d2 kernel specs), with --triples");
    app->add_option("--triples", opts->triples,
                    "only these designed triples V/D1/D2 of D,C,A requests (0,3,3/1,2,2/2,0,2)");
    app->add_flag("--non-interpolating", opts->nonInterpolating,
                  "also the non-interpolating value filters ('n' requests)");
    app->add_flag("--no-named", opts->noNamed, "without the named sets");
    app->add_flag("--no-designed", opts->noDesigned, "without the designed triples");
    app->add_option("--probe-points", opts->probePoints, "points timed per task")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    opts->timing.add(*app, TimingOptions::Spec().repeats(3).checkRepeats());
    opts->output.add(*app, OutputOptions::Spec().out("out/filters"));
    shard->addTo(*app);
    registerSweepFinish("filters", finishFilters);
    return {app, [=, &global]() {
        CF_CHECK(ConfigError, opts->resolution >= 9 && opts->resolution % 2 == 1,
                 "--resolution ", opts->resolution, ": expected an odd number >= 9");
        CF_CHECK(ConfigError, opts->frame.colorMax >= 0, "--color-max must be >= 0");
        const Eigen::Vector2i size = opts->frame.imageSize();
        Manifest manifest("experiment filters", global);
        manifest.recordOptions(*app);
        const double colorMax = opts->frame.colorMax > 0 ? opts->frame.colorMax : autoColorMax(size);
        manifest.setParameter("color_max_used", colorMax);
        SweepDefinition def;
        def.experiment = "filters";
        std::vector<std::string> cols = kColumns;
        def.tables = {{"filters", cols, {"ns_per_probe"}}};
        def.tasks = makeTasks(*opts);
        CF_CHECK(ConfigError, !def.tasks.empty(), "experiment filters: no tasks");
        def.parameters = sweepParameters(*app);
        def.parameters["color_max_used"] = colorMax;
        const FiltersOptions o = *opts;
        def.run = [o, &global, colorMax](TaskContext& t) { runTask(t, o, global, colorMax); };
        return runSweep(def, finishFilters, *shard, opts->output.path(), manifest, global);
    }};
}

}  // namespace curvflow::experiments
