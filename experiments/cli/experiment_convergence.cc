// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/experiment_convergence.cc
/// @brief `curvflow experiment convergence` (issue 7): how fast the measured curvature
/// converges as the grid is refined, for every filter set, and (through
/// experiments/common/levelset_study.h) the level-set and stability parts.
///
/// Curvature part: each analytic field (an off-centre SDF sphere, a tilted SDF torus, an
/// ellipsoid and Marschner–Lobb's 0.5 isosurface) is sampled densely at spacings
/// h0, h0/2, ..., h0/2^(levels-1) (nodes at integer multiples of h, so the finer lattices
/// contain the coarser ones), and probed at one seeded set of points ON its surface, the same
/// world points at every h. The reference is the same measure code fed with the field's exact
/// gradient and Hessian (so the error is the reconstruction's alone); before use that
/// reference is checked against the closed forms (sphere 1/r, TorusSdf::curvatures,
/// EllipsoidImplicit::surfaceCurvatures). Errors are absolute (1/world; Gaussian 1/world^2):
/// the sphere's flowline curvature is exactly 0, where no relative error exists.
///
/// One task = (field, level, filter set); tasks of one (field, level) share one sampled grid
/// through a deterministic cache. Observed orders log(e_h / e_{h/2}) / log 2 are computed by
/// the finisher from curvature.csv alone (orders.csv, report.md), beside the order the
/// kernels promise (curvature/kernel_properties.h; convergence_report.cc).
#include <openvdb/openvdb.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <iomanip>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <set>
#include <sstream>
#include <tuple>

#include "curvature/fields.h"
#include "curvature/kernel.h"
#include "curvature/kernel_properties.h"
#include "curvature/measure.h"
#include "curvature/probe.h"
#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "curvature/util/timer.h"
#include "experiments/cli/commands.h"
#include "experiments/cli/convergence_report.h"
#include "experiments/common/levelset_study.h"
#include "experiments/common/option_groups.h"
#include "experiments/common/options.h"
#include "experiments/common/sweep.h"

namespace curvflow::experiments {

namespace fs = std::filesystem;
using nlohmann::json;
using curvature::Measure;

namespace {

constexpr const char* kExperiment = "convergence";
using convergence::kTable;
using convergence::comparedMeasures;
constexpr const char* kKind = "curvature";
constexpr double kPi = 3.14159265358979323846;

struct ConvergenceOptions {
    OutputOptions output;
    std::string parts = "curvature,levelset,stability";
    std::string fields = "sphere,torus,ellipsoid,marschner-lobb";
    std::string filters;  // empty: every named set
    double h0 = 0.1;      // coarsest spacing of sphere, torus, ellipsoid (world units)
    double mlH0 = 0.04;   // coarsest spacing of Marschner–Lobb
    int levels = 4;
    int points = 500;
    int seed = 1;
};

// ---- the fields ----

/// The ellipsoid as the "ellipsoidal radius" |y| - 1, y = (x - c) / axes: the same zero set
/// (and level sets) as EllipsoidImplicit's quadric, but not a polynomial. The quadric itself
/// would be a poor test: every set whose d1 and d2 filters reproduce quadratics measures its
/// gradient and Hessian exactly, so its errors are float rounding only.
class EllipsoidRadius : public curvature::Field {
public:
    EllipsoidRadius(const Eigen::Vector3d& center, const Eigen::Vector3d& axes)
        : mQuadric(center, axes) {}
    curvature::FieldSample eval(const Eigen::Vector3d& x) const override {
        const curvature::FieldSample q = mQuadric.eval(x);  // F = |y|^2 - 1
        const double r = std::sqrt(std::max(1.0 + q.value, 0.0));
        curvature::FieldSample s;
        s.value = r - 1.0;
        if (r > 0.0) {  // phi(F) = sqrt(1 + F) - 1: phi' = 1/(2r), phi'' = -1/(4r^3)
            s.gradient = q.gradient / (2.0 * r);
            s.hessian = q.hessian / (2.0 * r) -
                        q.gradient * q.gradient.transpose() / (4.0 * r * r * r);
        }
        return s;
    }
    std::string name() const override { return "ellipsoid"; }
    const curvature::EllipsoidImplicit& quadric() const { return mQuadric; }

private:
    curvature::EllipsoidImplicit mQuadric;
};

// Fixed shapes (world units), off-centre and tilted so that no lattice symmetry helps.
const Eigen::Vector3d kSphereCenter(0.0123, -0.0217, 0.0071);
using convergence::kSphereRadius;
const Eigen::Vector3d kTorusCenter(0.011, -0.007, 0.013);
const Eigen::Vector3d kTorusAxis(0.2, -0.1, 1.0);
using convergence::kTorusMajor;
using convergence::kTorusMinor;
const Eigen::Vector3d kEllipsoidCenter(0.013, 0.009, -0.011);
const Eigen::Vector3d kEllipsoidAxes(0.7, 0.5, 0.35);
constexpr double kMlIso = 0.5;
constexpr double kMlHalfWidth = 0.6;  // ML points: |x|, |y| <= this (the isosurface near z = 0)

const std::vector<std::string>& knownFields() {
    static const std::vector<std::string> f = {"sphere", "torus", "ellipsoid", "marschner-lobb"};
    return f;
}

std::string canonicalField(std::string s) {
    if (s == "ml") s = "marschner-lobb";
    if (std::find(knownFields().begin(), knownFields().end(), s) == knownFields().end()) {
        std::string known;
        for (const auto& f : knownFields()) known += (known.empty() ? "" : ", ") + f;
        throw ConfigError(detail::concat("--fields: unknown field '", s, "' (known: ", known,
                                         ", ml)"));
    }
    return s;
}

std::unique_ptr<curvature::Field> makeField(const std::string& name) {
    if (name == "sphere") return std::make_unique<curvature::SphereSdf>(kSphereCenter, kSphereRadius);
    if (name == "torus")
        return std::make_unique<curvature::TorusSdf>(kTorusCenter, kTorusAxis, kTorusMajor,
                                                     kTorusMinor);
    if (name == "ellipsoid") return std::make_unique<EllipsoidRadius>(kEllipsoidCenter, kEllipsoidAxes);
    if (name == "marschner-lobb") return std::make_unique<curvature::MarschnerLobb>();
    throw ConfigError(detail::concat("convergence: unknown field '", name, "'"));
}

double isovalueOf(const std::string& field) { return field == "marschner-lobb" ? kMlIso : 0.0; }

/// Uniform double in [0, 1) from 53 raw bits (the same on every platform, unlike the
/// standard distributions).
double uniform01(std::uint64_t bits) { return static_cast<double>(bits >> 11) * 0x1.0p-53; }

/// The seeded probe points on the field's surface (world space), the same for every h.
std::vector<Eigen::Vector3d> surfacePoints(const std::string& field, int count, int seed) {
    std::uint64_t fieldHash = 1469598103934665603ull;  // FNV-1a: the same on every platform
    for (unsigned char c : field) fieldHash = (fieldHash ^ c) * 1099511628211ull;
    std::mt19937_64 rng(fieldHash ^ (static_cast<std::uint64_t>(seed) * 0x9E3779B97F4A7C15ull));
    auto u = [&] { return uniform01(rng()); };
    std::vector<Eigen::Vector3d> pts;
    pts.reserve(count);
    auto unitVector = [&] {
        const double z = 2.0 * u() - 1.0, phi = 2.0 * kPi * u();
        const double s = std::sqrt(std::max(0.0, 1.0 - z * z));
        return Eigen::Vector3d(s * std::cos(phi), s * std::sin(phi), z);
    };
    if (field == "sphere") {
        while (static_cast<int>(pts.size()) < count)
            pts.push_back(kSphereCenter + kSphereRadius * unitVector());
    } else if (field == "ellipsoid") {
        while (static_cast<int>(pts.size()) < count)
            pts.push_back(kEllipsoidCenter + kEllipsoidAxes.cwiseProduct(unitVector()));
    } else if (field == "torus") {
        const Eigen::Vector3d a = kTorusAxis.normalized();
        const Eigen::Vector3d e1 = a.unitOrthogonal(), e2 = a.cross(e1);
        while (static_cast<int>(pts.size()) < count) {
            const double theta = 2.0 * kPi * u(), phi = 2.0 * kPi * u();
            const Eigen::Vector3d radial = std::cos(theta) * e1 + std::sin(theta) * e2;
            pts.push_back(kTorusCenter + (kTorusMajor + kTorusMinor * std::cos(phi)) * radial +
                          kTorusMinor * std::sin(phi) * a);
        }
    } else {  // Marschner–Lobb: Newton along the gradient from (x, y, 0) to f = 0.5
        const curvature::MarschnerLobb ml;
        int attempts = 0;
        while (static_cast<int>(pts.size()) < count) {
            CF_CHECK(NumericalError, ++attempts <= 50 * count,
                     "convergence: could not place points on the Marschner-Lobb isosurface");
            Eigen::Vector3d x(kMlHalfWidth * (2.0 * u() - 1.0), kMlHalfWidth * (2.0 * u() - 1.0),
                              0.0);
            bool ok = false;
            for (int it = 0; it < 50 && !ok; ++it) {
                const curvature::FieldSample s = ml.eval(x);
                const double g2 = s.gradient.squaredNorm();
                if (!(g2 > 1e-6)) break;
                x -= (s.value - kMlIso) / g2 * s.gradient;
                ok = std::abs(ml.value(x) - kMlIso) < 1e-13;
            }
            if (ok && std::abs(x[0]) <= kMlHalfWidth && std::abs(x[1]) <= kMlHalfWidth &&
                std::abs(x[2]) < 0.5)
                pts.push_back(x);
        }
    }
    return pts;
}

/// The measures the curvature part compares.
curvature::MeasureSet comparedSet() {
    curvature::MeasureSet set;
    for (Measure m : comparedMeasures()) set.add(m);
    return set;
}

/// The exact measures at every point (the field's own gradient and Hessian through the same
/// measure code), checked against the closed forms where there are some.
std::vector<curvature::MeasureValues> exactMeasures(const std::string& fieldName,
                                                    const curvature::Field& field,
                                                    const std::vector<Eigen::Vector3d>& pts) {
    const curvature::MeasureSet set = comparedSet();
    std::vector<curvature::MeasureValues> out;
    out.reserve(pts.size());
    double worst = 0.0;
    for (const Eigen::Vector3d& x : pts) {
        const curvature::FieldSample f = field.eval(x);
        curvature::Sample s;
        s.value = f.value;
        s.gradient = f.gradient;
        s.hessian = f.hessian;
        const curvature::MeasureValues v = evaluate(s, set, curvature::Inside::Lower);
        CF_CHECK(NumericalError, v.flags == curvature::kProbeOk, "convergence: ", fieldName,
                 ": exact gradient vanishes at a probe point");
        double k1 = 0, k2 = 0, mean = 0, gauss = 0, flow = 0;
        bool closed = true, hasFlow = false;
        if (fieldName == "sphere") {
            k1 = k2 = 1.0 / (x - kSphereCenter).norm();
            mean = k1;
            gauss = k1 * k1;
            hasFlow = true;  // straight flowlines
        } else if (fieldName == "torus") {
            static_cast<const curvature::TorusSdf&>(field).curvatures(x, k1, k2);
            mean = 0.5 * (k1 + k2);
            gauss = k1 * k2;
            hasFlow = true;  // an SDF: straight flowlines
        } else if (fieldName == "ellipsoid") {
            static_cast<const EllipsoidRadius&>(field).quadric().surfaceCurvatures(x, mean, gauss);
            const double d = std::sqrt(std::max(0.0, mean * mean - gauss));
            k1 = mean + d;
            k2 = mean - d;
        } else {
            closed = false;
        }
        if (closed) {
            const double scale = std::max(1.0, std::abs(k1) + std::abs(k2));
            worst = std::max({worst, std::abs(v[Measure::K1] - k1) / scale,
                              std::abs(v[Measure::K2] - k2) / scale,
                              std::abs(v[Measure::Mean] - mean) / scale,
                              std::abs(v[Measure::Gauss] - gauss) / (scale * scale)});
            if (hasFlow) worst = std::max(worst, std::abs(v[Measure::Flowline] - flow) / scale);
        }
        out.push_back(v);
    }
    // k1, k2 = (T +- sqrt(2F^2 - T^2))/2: at an umbilic (the whole sphere) the root of a
    // rounding-sized difference costs ~sqrt(eps) ~ 1e-8 relative, hence 1e-6 here.
    CF_CHECK(NumericalError, worst < 1e-6, "convergence: ", fieldName,
             ": curvature from the exact derivatives differs from the closed form by ", worst,
             " (relative)");
    return out;
}

/// Largest probe radius (support/2) of the filter sets, for the grid margin.
int maxRadius(const std::vector<std::string>& filterSets) {
    int r = 1;
    for (const auto& f : filterSets) r = std::max(r, curvature::FilterSet::fromSpec(f).radius());
    return r;
}

/// Everything one (field, seed, points) needs: the field, its points and their exact measures.
struct FieldSetup {
    std::unique_ptr<curvature::Field> field;
    std::vector<Eigen::Vector3d> points;
    std::vector<curvature::MeasureValues> exact;
};

/// Deterministic caches shared by the tasks of one process (a sampled grid per (field, h),
/// the last one kept; the points per field). Results never depend on what is cached.
class Cache {
public:
    const FieldSetup& setup(const std::string& field, int points, int seed) {
        std::lock_guard<std::mutex> lock(mMutex);
        const std::string key = detail::concat(field, "/", points, "/", seed);
        auto it = mSetups.find(key);
        if (it != mSetups.end()) return *it->second;
        auto s = std::make_unique<FieldSetup>();
        s->field = makeField(field);
        s->points = surfacePoints(field, points, seed);
        s->exact = exactMeasures(field, *s->field, s->points);
        return *(mSetups[key] = std::move(s));
    }

    openvdb::FloatGrid::Ptr grid(const std::string& field, const FieldSetup& setup, double h,
                                 int radius) {
        std::lock_guard<std::mutex> lock(mMutex);
        std::ostringstream key;
        key << std::setprecision(17) << field << '/' << h << '/' << radius << '/'
            << setup.points.size() << '/' << setup.points.front().transpose();
        if (mGridKey == key.str() && mGrid) return mGrid;
        Eigen::Vector3d lo = setup.points.front(), hi = lo;
        for (const auto& p : setup.points) {
            lo = lo.cwiseMin(p);
            hi = hi.cwiseMax(p);
        }
        const int m = radius + 1;
        openvdb::CoordBBox box(
            openvdb::Coord(static_cast<int>(std::floor(lo[0] / h)) - m,
                           static_cast<int>(std::floor(lo[1] / h)) - m,
                           static_cast<int>(std::floor(lo[2] / h)) - m),
            openvdb::Coord(static_cast<int>(std::ceil(hi[0] / h)) + m,
                           static_cast<int>(std::ceil(hi[1] / h)) + m,
                           static_cast<int>(std::ceil(hi[2] / h)) + m));
        CF_CHECK(ConfigError, static_cast<double>(box.volume()) <= 4.0e8, "convergence: ", field,
                 " at h = ", h, " needs ", box.volume(), " samples (over 4e8): use a larger --h0 "
                 "or fewer --levels");
        openvdb::math::Transform::Ptr xform = openvdb::math::Transform::createLinearTransform(h);
        mGrid.reset();  // free the previous grid before sampling the next
        mGrid = curvature::sampleField(*setup.field, *xform, box);
        mGridKey = key.str();
        return mGrid;
    }

private:
    std::mutex mMutex;
    std::map<std::string, std::unique_ptr<FieldSetup>> mSetups;
    std::string mGridKey;
    openvdb::FloatGrid::Ptr mGrid;
};

Cache& cache() {
    static Cache c;
    return c;
}

/// Split a list of filter sets on commas, keeping commas that belong to a kernel spec
/// ("tmf:0,3,4/..."): a piece that does not start with a letter continues the previous one.
std::vector<std::string> splitFilterList(const std::string& s) {
    std::vector<std::string> out;
    std::string piece;
    std::istringstream in(s);
    while (std::getline(in, piece, ',')) {
        const bool cont = !piece.empty() && !std::isalpha(static_cast<unsigned char>(piece[0]));
        if (cont && !out.empty())
            out.back() += "," + piece;
        else if (!piece.empty())
            out.push_back(piece);
    }
    return out;
}

std::vector<std::string> splitList(const std::string& s) {
    std::vector<std::string> out;
    std::string piece;
    std::istringstream in(s);
    while (std::getline(in, piece, ','))
        if (!piece.empty()) out.push_back(piece);
    return out;
}

std::vector<std::string> filterSetsOf(const ConvergenceOptions& o) {
    std::vector<std::string> sets =
        o.filters.empty() ? curvature::namedFilterSets() : splitFilterList(o.filters);
    CF_CHECK(ConfigError, !sets.empty(), "--filters: no filter set given");
    for (const auto& f : sets) {
        try {
            (void)curvature::FilterSet::fromSpec(f);
        } catch (const ConfigError& e) {
            throw ConfigError(detail::concat("--filters: ", e.what()));
        }
    }
    return sets;
}

std::vector<SweepTask> curvatureTasks(const ConvergenceOptions& o) {
    CF_CHECK(ConfigError, o.levels >= 2 && o.levels <= 8, "--levels ", o.levels,
             ": must be in 2..8 (an order needs two spacings)");
    CF_CHECK(ConfigError, std::isfinite(o.h0) && o.h0 > 0 && o.h0 <= 0.5, "--h0 ", o.h0,
             ": must be in (0, 0.5]");
    CF_CHECK(ConfigError, std::isfinite(o.mlH0) && o.mlH0 > 0 && o.mlH0 <= 0.5, "--ml-h0 ",
             o.mlH0, ": must be in (0, 0.5]");
    CF_CHECK(ConfigError, o.points >= 1 && o.points <= 1000000, "--points ", o.points,
             ": must be in 1..1000000");
    std::vector<std::string> fields;
    for (const auto& f : splitList(o.fields)) {
        const std::string c = canonicalField(f);
        if (std::find(fields.begin(), fields.end(), c) == fields.end()) fields.push_back(c);
    }
    CF_CHECK(ConfigError, !fields.empty(), "--fields: no field given");
    const std::vector<std::string> sets = filterSetsOf(o);
    const int radius = maxRadius(sets);
    std::vector<SweepTask> tasks;
    for (const auto& field : fields) {
        const double h0 = field == "marschner-lobb" ? o.mlH0 : o.h0;
        for (int level = 0; level < o.levels; ++level) {
            const double h = h0 / std::ldexp(1.0, level);
            for (const auto& set : sets) {
                std::ostringstream label;
                label << field << " h=" << std::setprecision(6) << h << ' ' << set;
                tasks.push_back({label.str(),
                                 json{{"kind", kKind},
                                      {"field", field},
                                      {"filters", set},
                                      {"level", level},
                                      {"h", h},
                                      {"points", o.points},
                                      {"seed", o.seed},
                                      {"radius", radius}}});
            }
        }
    }
    return tasks;
}

SweepTable curvatureTable() {
    return {kTable,
            {"field", "filters", "level", "h", "measure", "rms_error", "max_error", "exact_rms",
             "rel_rms_error", "points", "ns_per_probe"},
            {"ns_per_probe"}};
}

void runCurvatureTask(TaskContext& t) {
    const json& p = t.params();
    const std::string field = p.at("field").get<std::string>();
    const std::string setName = p.at("filters").get<std::string>();
    const double h = p.at("h").get<double>();
    const int level = p.at("level").get<int>();
    const FieldSetup& setup =
        cache().setup(field, p.at("points").get<int>(), p.at("seed").get<int>());
    const openvdb::FloatGrid::Ptr grid =
        cache().grid(field, setup, h, p.at("radius").get<int>());
    const curvature::FilterSet filters = curvature::FilterSet::fromSpec(setName);
    const curvature::MeasureSet set = comparedSet();
    const double iso = isovalueOf(field);

    const std::size_t n = setup.points.size();
    std::vector<curvature::MeasureValues> got(n);
    curvature::Probe probe(*grid, filters);
    auto pass = [&](bool keep) {
        probe.visit([&](auto& pr) {
            for (std::size_t i = 0; i < n; ++i) {
                curvature::Sample s = pr.atWorld(setup.points[i], curvature::Need::Hessian);
                s.value -= iso;
                const curvature::MeasureValues v = evaluate(s, set, curvature::Inside::Lower);
                if (keep) got[i] = v;
            }
        });
    };
    // The first pass gives the values; the timing is the fastest of repeated passes (at least
    // 20 ms in all, at most 50 passes), single-threaded.
    pass(true);
    double best = std::numeric_limits<double>::infinity(), total = 0.0;
    for (int rep = 0; rep < 50 && (rep < 3 || total < 0.02); ++rep) {
        WallTimer timer;
        pass(false);
        const double s = timer.seconds();
        best = std::min(best, s);
        total += s;
    }
    const double nsPerProbe = best * 1e9 / static_cast<double>(n);

    for (Measure m : comparedMeasures()) {
        double sum2 = 0.0, maxErr = 0.0, exact2 = 0.0;
        std::int64_t used = 0;
        for (std::size_t i = 0; i < n; ++i) {
            if (got[i].flags != curvature::kProbeOk) continue;  // off the band or |g| ~ 0
            const double e = got[i][m] - setup.exact[i][m];
            sum2 += e * e;
            exact2 += setup.exact[i][m] * setup.exact[i][m];
            maxErr = std::max(maxErr, std::abs(e));
            ++used;
        }
        CF_CHECK(NumericalError, used > 0, "convergence: ", field, " h=", h, " ", setName,
                 ": no probe point gave a valid measurement");
        const double rms = std::sqrt(sum2 / used), exactRms = std::sqrt(exact2 / used);
        const double rel = exactRms > 1e-12 ? rms / exactRms
                                            : std::numeric_limits<double>::quiet_NaN();
        t.addRow(kTable, CsvRow() << field << setName << level << h
                                  << std::string(curvature::name(m)) << rms << maxErr << exactRms
                                  << rel << used << nsPerProbe);
    }
}

void finishConvergence(const fs::path& dir, const json& parameters, Manifest& manifest) {
    std::ostringstream report;
    convergence::finishCurvature(dir, manifest, report);
    finishLevelsetStudy(dir, parameters, manifest);
    const fs::path ls = dir / "levelset_report.md";
    if (fs::exists(ls)) report << readFile(ls) << '\n';
    const std::string text = report.str();
    if (!text.empty()) {
        writeFileAtomically(dir / "report.md", text);
        manifest.addOutput(dir / "report.md");
    }
}

std::set<std::string> parseParts(const std::string& s) {
    static const std::set<std::string> known = {"curvature", "levelset", "stability"};
    std::set<std::string> parts;
    for (const auto& p : splitList(s)) {
        CF_CHECK(ConfigError, known.count(p), "--parts: unknown part '", p,
                 "' (known: curvature, levelset, stability)");
        parts.insert(p);
    }
    CF_CHECK(ConfigError, !parts.empty(), "--parts: no part given");
    return parts;
}

}  // namespace

Command addConvergenceExperiment(CLI::App& experiment, const GlobalOptions& global) {
    auto opts = std::make_shared<ConvergenceOptions>();
    auto ls = std::make_shared<LevelsetStudyOptions>();
    auto shard = std::make_shared<ShardOptions>();
    CLI::App* app = experiment.add_subcommand(
        "convergence", "convergence orders: curvature error against h for every filter set, "
                       "level-set flows against resolution, evolver stability against dt");
    opts->output.add(*app, OutputOptions::Spec().out("out/convergence"));
    app->add_option("--parts", opts->parts, "parts to run: curvature, levelset, stability")
        ->capture_default_str();
    app->add_option("--fields", opts->fields,
                    "curvature part: fields (sphere, torus, ellipsoid, marschner-lobb or ml)")
        ->capture_default_str();
    app->add_option("--filters", opts->filters,
                    "curvature part: filter sets, comma separated (default: every named set)")
        ->capture_default_str();
    app->add_option("--h0", opts->h0,
                    "curvature part: coarsest spacing of sphere, torus, ellipsoid (world units)")
        ->capture_default_str();
    app->add_option("--ml-h0", opts->mlH0,
                    "curvature part: coarsest spacing of Marschner-Lobb (world units)")
        ->capture_default_str();
    app->add_option("--levels", opts->levels,
                    "curvature part: number of spacings h0, h0/2, ... (2..8)")
        ->capture_default_str();
    app->add_option("--points", opts->points, "curvature part: probe points per field")
        ->capture_default_str();
    app->add_option("--seed", opts->seed, "curvature part: seed of the probe points")
        ->capture_default_str();
    ls->addTo(*app);
    shard->addTo(*app);
    registerSweepFinish(kExperiment, finishConvergence);
    return {app, [=, &global]() {
                Manifest manifest("experiment convergence", global);
                manifest.recordOptions(*app);
                const std::set<std::string> parts = parseParts(opts->parts);
                SweepDefinition def;
                def.experiment = kExperiment;
                def.tables = {curvatureTable()};
                for (auto& t : levelsetStudyTables()) def.tables.push_back(t);
                if (parts.count("curvature")) def.tasks = curvatureTasks(*opts);
                std::set<std::string> lsParts;
                for (const char* p : {"levelset", "stability"})
                    if (parts.count(p)) lsParts.insert(p);
                if (!lsParts.empty())
                    for (auto& t : levelsetStudyTasks(*ls, lsParts)) def.tasks.push_back(t);
                def.parameters = sweepParameters(*app);
                def.run = [](TaskContext& t) {
                    if (isLevelsetStudyTask(t.task()))
                        runLevelsetStudyTask(t);
                    else
                        runCurvatureTask(t);
                };
                return runSweep(def, finishConvergence, *shard, opts->output.path(), manifest, global);
            }};
}

}  // namespace curvflow::experiments
