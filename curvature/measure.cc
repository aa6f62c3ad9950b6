// SPDX-License-Identifier: Apache-2.0
#include "curvature/measure.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>

#include "curvature/util/error.h"

namespace curvflow::curvature {

namespace {

constexpr std::uint32_t bit(Measure m) { return 1u << static_cast<int>(m); }

/// The ONE table of measures: name, aliases, components, own derivative need, prerequisites.
struct MeasureInfo {
    Measure measure;
    std::string_view name;
    std::string_view aliases;  // comma separated
    int components;
    Need need;
    std::uint32_t requires;  // direct prerequisites (closed transitively in MeasureSet::add)
};

constexpr MeasureInfo kTable[kMeasureCount] = {
    {Measure::Value, "value", "val,v", 1, Need::Value, 0},
    {Measure::Gradient, "gradient", "grad,gv", 3, Need::Gradient, 0},
    {Measure::GradMag, "gradmag", "gm", 1, Need::Gradient, bit(Measure::Gradient)},
    {Measure::Normal, "normal", "n", 3, Need::Gradient, bit(Measure::GradMag)},
    {Measure::Hessian, "hessian", "hess,h", 6, Need::Hessian, 0},
    {Measure::GeometryTensor, "geomtensor", "gten,geometry-tensor", 6, Need::Hessian,
     bit(Measure::Normal) | bit(Measure::Hessian)},
    {Measure::K1, "k1", "", 1, Need::Hessian, bit(Measure::GeometryTensor)},
    {Measure::K2, "k2", "", 1, Need::Hessian, bit(Measure::GeometryTensor)},
    {Measure::Mean, "mean", "meancurv,mc,kmean", 1, Need::Hessian,
     bit(Measure::K1) | bit(Measure::K2)},
    {Measure::Gauss, "gauss", "gaussian,gausscurv,gc,kgauss", 1, Need::Hessian,
     bit(Measure::K1) | bit(Measure::K2)},
    {Measure::Total, "total", "totalcurv,tc,ktotal", 1, Need::Hessian,
     bit(Measure::GeometryTensor)},
    {Measure::Flowline, "flowline", "flowlinecurv,fc,kflow", 1, Need::Hessian,
     bit(Measure::Normal) | bit(Measure::Hessian)},
    {Measure::View, "kv", "view,kview", 1, Need::Hessian,
     bit(Measure::GeometryTensor) | bit(Measure::Normal)},
    {Measure::NdotV, "ndotv", "", 1, Need::Gradient, bit(Measure::Normal)},
    {Measure::Dir1, "dir1", "cdir1", 3, Need::Hessian, bit(Measure::K1) | bit(Measure::K2)},
    {Measure::Dir2, "dir2", "cdir2", 3, Need::Hessian, bit(Measure::K1) | bit(Measure::K2)},
    {Measure::ShapeIndex, "shapeindex", "si", 1, Need::Hessian,
     bit(Measure::K1) | bit(Measure::K2)},
    {Measure::Curvedness, "curvedness", "cv", 1, Need::Hessian,
     bit(Measure::K1) | bit(Measure::K2)},
};

struct Offsets {
    int offset[kMeasureCount + 1];
    constexpr Offsets() : offset() {
        offset[0] = 0;
        for (int i = 0; i < kMeasureCount; ++i) offset[i + 1] = offset[i] + kTable[i].components;
    }
};
constexpr Offsets kOffsets;
static_assert(kOffsets.offset[kMeasureCount] == kMeasureComponents, "update kMeasureComponents");

constexpr bool tableInOrder() {
    for (int i = 0; i < kMeasureCount; ++i) {
        if (static_cast<int>(kTable[i].measure) != i) return false;
    }
    return true;
}
static_assert(tableInOrder(), "kTable must follow the order of enum Measure");

const MeasureInfo& info(Measure m) { return kTable[static_cast<int>(m)]; }

bool matchesAlias(std::string_view aliases, std::string_view s) {
    while (!aliases.empty()) {
        const std::size_t comma = aliases.find(',');
        if (aliases.substr(0, comma) == s) return true;
        if (comma == std::string_view::npos) break;
        aliases.remove_prefix(comma + 1);
    }
    return false;
}

}  // namespace

int componentCount(Measure m) { return info(m).components; }
int componentOffset(Measure m) { return kOffsets.offset[static_cast<int>(m)]; }
std::string_view name(Measure m) { return info(m).name; }
Need need(Measure m) { return info(m).need; }
bool needsView(Measure m) { return m == Measure::View || m == Measure::NdotV; }

std::vector<std::string> columnNames(Measure m) {
    const std::string base(name(m));
    switch (componentCount(m)) {
        case 3: return {base + "_x", base + "_y", base + "_z"};
        case 6:
            return {base + "_xx", base + "_xy", base + "_xz", base + "_yy", base + "_yz",
                    base + "_zz"};
        default: return {base};
    }
}

std::optional<Measure> measureFromName(std::string_view s) {
    for (const MeasureInfo& mi : kTable) {
        if (mi.name == s || matchesAlias(mi.aliases, s)) return mi.measure;
    }
    return std::nullopt;
}

std::vector<std::string> measureNames() {
    std::vector<std::string> out;
    for (const MeasureInfo& mi : kTable) out.emplace_back(mi.name);
    return out;
}

Measure parseMeasure(std::string_view s) {
    if (auto m = measureFromName(s)) return *m;
    std::string known;
    for (const MeasureInfo& mi : kTable) known += (known.empty() ? "" : ",") + std::string(mi.name);
    throw ConfigError(detail::concat("unknown measure '", s, "'; known measures: ", known));
}

MeasureSet& MeasureSet::add(Measure m) {
    if (!asked(m)) mOrder.push_back(m);
    mAsked |= bit(m);
    // close over prerequisites (the table is small: iterate to a fixed point)
    std::uint32_t closed = mClosed | bit(m);
    for (bool grew = true; grew;) {
        grew = false;
        for (const MeasureInfo& mi : kTable) {
            if ((closed & bit(mi.measure)) && (closed | mi.requires) != closed) {
                closed |= mi.requires;
                grew = true;
            }
        }
    }
    mClosed = closed;
    for (const MeasureInfo& mi : kTable) {
        if ((mClosed & bit(mi.measure)) && mi.need > mNeed) mNeed = mi.need;
    }
    return *this;
}

MeasureSet MeasureSet::parse(std::string_view list) {
    MeasureSet set;
    while (!list.empty()) {
        const std::size_t comma = list.find(',');
        std::string_view item = list.substr(0, comma);
        while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
        while (!item.empty() && item.back() == ' ') item.remove_suffix(1);
        if (!item.empty()) set.add(parseMeasure(item));
        if (comma == std::string_view::npos) break;
        list.remove_prefix(comma + 1);
    }
    CF_CHECK(ConfigError, !set.empty(), "empty measure list; known measures: ",
             [] {
                 std::string s;
                 for (const auto& n : measureNames()) s += (s.empty() ? "" : ",") + n;
                 return s;
             }());
    return set;
}

bool MeasureSet::needsView() const {
    return contains(Measure::View) || contains(Measure::NdotV);
}

Inside parseInside(std::string_view s) {
    if (s == "lower") return Inside::Lower;
    if (s == "higher") return Inside::Higher;
    throw ConfigError(detail::concat("inside must be 'lower' (SDFs: negative inside) or 'higher' "
                                     "(CT: dense inside), got '", s, "'"));
}

std::string_view name(Inside inside) { return inside == Inside::Lower ? "lower" : "higher"; }

namespace {
void putSym(double* p, const Eigen::Matrix3d& M) {
    p[0] = M(0, 0); p[1] = M(0, 1); p[2] = M(0, 2);
    p[3] = M(1, 1); p[4] = M(1, 2); p[5] = M(2, 2);
}
void putVec(double* p, const Eigen::Vector3d& v) { p[0] = v[0]; p[1] = v[1]; p[2] = v[2]; }
}  // namespace

MeasureValues evaluate(const Sample& sample, const MeasureSet& set, Inside inside,
                       const Eigen::Vector3d& view, const EvaluateOptions& options) {
    MeasureValues out;
    out.flags = sample.flags;
    double* v = out.v.data();
    if (set.contains(Measure::Value)) v[componentOffset(Measure::Value)] = sample.value;
    if (set.maxNeed() == Need::Value) return out;
    if (set.contains(Measure::Gradient)) putVec(v + componentOffset(Measure::Gradient), sample.gradient);
    if (set.contains(Measure::Hessian)) putSym(v + componentOffset(Measure::Hessian), sample.hessian);
    const Eigen::Vector3d& g = sample.gradient;
    const double g2 = g.squaredNorm();
    const double gradMag = std::sqrt(g2);
    if (set.contains(Measure::GradMag)) v[componentOffset(Measure::GradMag)] = gradMag;
    if (!set.contains(Measure::Normal)) return out;
    if (!(gradMag > options.gradientThreshold) || !std::isfinite(gradMag)) {
        out.flags |= kSmallGradient;  // normal and curvature undefined: leave them 0
        return out;
    }
    const double s = static_cast<double>(static_cast<int>(inside));
    const double invMag = 1.0 / gradMag;
    const Eigen::Vector3d n = (s * invMag) * g;  // n = s g/|g|
    putVec(v + componentOffset(Measure::Normal), n);
    if (set.contains(Measure::NdotV)) {
        const double vn = view.norm();
        v[componentOffset(Measure::NdotV)] = vn > 0.0 ? n.dot(view) / vn : 0.0;
    }
    if (set.maxNeed() != Need::Hessian || !sample.hessian.allFinite()) return out;
    // Everything below is written with the unnormalised g and 1/|g|^2, so the two square
    // roots (|g| and the curvature discriminant) are not chained: the evaluation is
    // latency-bound, and this shortens its critical path by one sqrt and one division.
    const Eigen::Matrix3d& H = sample.hessian;
    const double inv2 = 1.0 / g2;
    const Eigen::Vector3d hg = H * g;  // H g, shared by the flowline and geometry-tensor terms
    const double gHg = g.dot(hg) * inv2;
    if (set.contains(Measure::Flowline)) {
        // |P H n| / |g| = |P H g| / |g|^2   (Sec. 7)
        v[componentOffset(Measure::Flowline)] = (hg - g * gHg).norm() * inv2;
    }
    if (!set.contains(Measure::GeometryTensor)) return out;
    // P H P with P = I - g g^T/|g|^2, expanded (exactly symmetric, 36 multiply-adds):
    //   P H P = H - (g (Hg)^T + (Hg) g^T)/|g|^2 + (g.Hg/|g|^2) g g^T/|g|^2,
    // and G = s P H P/|g|: trace and Frobenius norm of G follow from those of P H P.
    Eigen::Matrix3d PHP;
    for (int i = 0; i < 3; ++i) {
        for (int j = i; j < 3; ++j) {
            PHP(i, j) = H(i, j) - (g[i] * hg[j] + hg[i] * g[j] - gHg * g[i] * g[j]) * inv2;
            PHP(j, i) = PHP(i, j);
        }
    }
    const double trP = PHP.trace(), f2P = PHP.squaredNorm();
    const double q = s * invMag;
    const Eigen::Matrix3d G = q * PHP;
    putSym(v + componentOffset(Measure::GeometryTensor), G);
    const double T = q * trP;
    const double F2 = f2P * invMag * invMag;
    // (k1 - k2)^2 = 2 |G|^2 - tr(G)^2 cancels catastrophically near umbilics (k1 = k2: a
    // sphere gives |k1 - k2| ~ 1e-8 k from round-off). The same quantity as a sum of squares
    // does not: with D = PHP - (tr/2) P (the traceless tangential part), 2 |D|^2 = that.
    double d2 = 0.0;
    const double half = 0.5 * trP;
    for (int i = 0; i < 3; ++i) {
        for (int j = i; j < 3; ++j) {
            const double D = PHP(i, j) - half * ((i == j ? 1.0 : 0.0) - g[i] * g[j] * inv2);
            d2 += (i == j ? 1.0 : 2.0) * D * D;
        }
    }
    const double root = std::sqrt(2.0 * d2) * invMag;
    const double k1 = 0.5 * (T + root), k2 = 0.5 * (T - root);
    v[componentOffset(Measure::K1)] = k1;
    v[componentOffset(Measure::K2)] = k2;
    if (set.contains(Measure::Mean)) v[componentOffset(Measure::Mean)] = 0.5 * (k1 + k2);
    if (set.contains(Measure::Gauss)) v[componentOffset(Measure::Gauss)] = k1 * k2;
    if (set.contains(Measure::Total)) v[componentOffset(Measure::Total)] = std::sqrt(F2);
    if (set.contains(Measure::Curvedness)) {
        v[componentOffset(Measure::Curvedness)] = std::sqrt(0.5 * (k1 * k1 + k2 * k2));
    }
    if (set.contains(Measure::ShapeIndex) || set.contains(Measure::Dir1) ||
        set.contains(Measure::Dir2) || set.contains(Measure::View)) {
        Curvature c;
        c.valid = true;
        c.gradMag = gradMag;
        c.normal = n;
        c.geometryTensor = G;
        c.k1 = k1;
        c.k2 = k2;
        if (set.contains(Measure::ShapeIndex)) v[componentOffset(Measure::ShapeIndex)] = c.shapeIndex();
        if (set.contains(Measure::View)) v[componentOffset(Measure::View)] = viewCurvature(c, view);
        if (set.contains(Measure::Dir1) || set.contains(Measure::Dir2)) {
            Eigen::Vector3d d1, d2;
            principalDirections(c, d1, d2);
            putVec(v + componentOffset(Measure::Dir1), d1);
            putVec(v + componentOffset(Measure::Dir2), d2);
        }
    }
    return out;
}

std::vector<MeasureValues> measureAtPoints(const openvdb::FloatGrid& grid, const FilterSet& filters,
                                           const MeasureSet& set, Inside inside,
                                           const std::vector<Eigen::Vector3d>& pointsWorld,
                                           const Eigen::Vector3d& view,
                                           const EvaluateOptions& options) {
    std::vector<MeasureValues> out(pointsWorld.size());
    { Probe check(grid, filters); }  // throw here, on the calling thread, if unusable
    const Need need = set.maxNeed();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, pointsWorld.size(), 2048),
                      [&](const tbb::blocked_range<std::size_t>& r) {
        Probe probe(grid, filters);
        probe.visit([&](auto& p) {
            p.setGradientThreshold(options.gradientThreshold);
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                out[i] = evaluate(p.atWorld(pointsWorld[i], need), set, inside, view, options);
            }
        });
    });
    return out;
}

}  // namespace curvflow::curvature
