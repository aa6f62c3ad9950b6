// SPDX-License-Identifier: Apache-2.0
#include "curvature/measure.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>
#include <cstring>

#include "curvature/util/error.h"
#include "curvature/util/lanes.h"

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

/// Four doubles in one vector (curvature/util/lanes.h: + - * / act lane by lane).
using V4 = simd::D4;
inline double sqrtOf(double x) { return std::sqrt(x); }
CURVFLOW_INLINE V4 sqrtOf(V4 x) { return simd::sqrt(x); }

template <class T>
struct Core {
    T gm, n[3], flow, G[6], k1, k2, F2;
};
constexpr int kSym[3][3] = {{0, 1, 2}, {1, 3, 4}, {2, 4, 5}};

/// The curvature arithmetic of evaluate(), one definition for one sample (T = double) and for
/// four side by side (T = V4, lane by lane), so that the scalar and the batched paths give
/// the same bits: every step is a correctly rounded IEEE multiply, add, divide or square
/// root in one fixed order, and this file is compiled with -ffp-contract=off (CMakeLists.txt,
/// curvflow_exact_fp: no fused multiply-adds in one path and not the other). The four-lane
/// core is a lane kernel, instantiated plainly and for AVX2 (curvatureCore4). Symmetric
/// matrices are stored xx, xy, xz, yy, yz, zz.
///
/// It is written with the unnormalised g and 1/|g|^2, so the two square roots (|g| and the
/// curvature discriminant) are not chained: the evaluation is latency-bound, and this
/// shortens its critical path by one sqrt and one division.
///
/// Flow and Total: whether to compute out.flow and out.F2 (a square root and ~15 operations,
/// and ~14); the other outputs do not depend on them.
template <class T, bool Flow = true, bool Total = true>
CURVFLOW_INLINE void curvatureCore(const T (&g)[3], const T (&h)[6],
                                                         double s, Core<T>& out) {
    const T g2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
    const T gm = sqrtOf(g2);
    const T invMag = 1.0 / gm;
    const T q = s * invMag;  // n = s g/|g|, G = s P H P/|g|
    out.gm = gm;
    for (int i = 0; i < 3; ++i) out.n[i] = q * g[i];
    const T inv2 = 1.0 / g2;
    T hg[3];  // H g, shared by the flowline and geometry-tensor terms
    for (int i = 0; i < 3; ++i) {
        hg[i] = h[kSym[i][0]] * g[0] + h[kSym[i][1]] * g[1] + h[kSym[i][2]] * g[2];
    }
    const T gHg = (g[0] * hg[0] + g[1] * hg[1] + g[2] * hg[2]) * inv2;
    if constexpr (Flow) {
        // flowline: |P H n| / |g| = |P H g| / |g|^2   (Sec. 7)
        const T r0 = hg[0] - g[0] * gHg, r1 = hg[1] - g[1] * gHg, r2 = hg[2] - g[2] * gHg;
        out.flow = sqrtOf(r0 * r0 + r1 * r1 + r2 * r2) * inv2;
    }
    // P H P with P = I - g g^T/|g|^2, expanded (exactly symmetric):
    //   P H P = H - (g (Hg)^T + (Hg) g^T)/|g|^2 + (g.Hg/|g|^2) g g^T/|g|^2
    T P[6];
    for (int i = 0; i < 3; ++i) {
        for (int j = i; j < 3; ++j) {
            P[kSym[i][j]] = h[kSym[i][j]] - (g[i] * hg[j] + hg[i] * g[j] - gHg * g[i] * g[j]) * inv2;
        }
    }
    const T trP = P[0] + P[3] + P[5];
    for (int k = 0; k < 6; ++k) out.G[k] = q * P[k];
    const T T_ = q * trP;
    if constexpr (Total) {
        const T f2P = P[0] * P[0] + P[3] * P[3] + P[5] * P[5] +
                      2.0 * (P[1] * P[1] + P[2] * P[2] + P[4] * P[4]);
        out.F2 = f2P * invMag * invMag;
    }
    // (k1 - k2)^2 = 2 |G|^2 - tr(G)^2 cancels catastrophically near umbilics (k1 = k2: a
    // sphere gives |k1 - k2| ~ 1e-8 k from round-off). The same quantity as a sum of
    // squares does not: with D = PHP - (tr/2) P (the traceless tangential part), 2 |D|^2.
    T d2{};
    const T half = 0.5 * trP;
    for (int i = 0; i < 3; ++i) {
        for (int j = i; j < 3; ++j) {
            const T D = P[kSym[i][j]] - half * ((i == j ? 1.0 : 0.0) - g[i] * g[j] * inv2);
            d2 += (i == j ? 1.0 : 2.0) * D * D;
        }
    }
    const T root = sqrtOf(2.0 * d2) * invMag;
    out.k1 = 0.5 * (T_ + root);
    out.k2 = 0.5 * (T_ - root);
}

template <bool Flow, bool Total>
void curvatureCore4Plain(const V4 (&g)[3], const V4 (&h)[6], double s, Core<V4>& out) {
    curvatureCore<V4, Flow, Total>(g, h, s, out);
}
#if CURVFLOW_X86
template <bool Flow, bool Total>
CURVFLOW_TARGET_AVX2 void curvatureCore4Avx2(const V4 (&g)[3], const V4 (&h)[6], double s,
                                             Core<V4>& out) {
    curvatureCore<V4, Flow, Total>(g, h, s, out);
}
#endif
/// The four-lane core with only the optional outputs `set` asks (the flowline, the total
/// curvature), in the instantiation simd::active() names (read per call).
void curvatureCore4(const MeasureSet& set, const V4 (&g)[3], const V4 (&h)[6], double s,
                    Core<V4>& out) {
    const int variant = (set.contains(Measure::Flowline) ? 1 : 0) | (set.contains(Measure::Total) ? 2 : 0);
#if CURVFLOW_X86
    if (simd::avx2()) {
        switch (variant) {
            case 0: curvatureCore4Avx2<false, false>(g, h, s, out); return;
            case 1: curvatureCore4Avx2<true, false>(g, h, s, out); return;
            case 2: curvatureCore4Avx2<false, true>(g, h, s, out); return;
            default: curvatureCore4Avx2<true, true>(g, h, s, out); return;
        }
    }
#endif
    switch (variant) {
        case 0: curvatureCore4Plain<false, false>(g, h, s, out); return;
        case 1: curvatureCore4Plain<true, false>(g, h, s, out); return;
        case 2: curvatureCore4Plain<false, true>(g, h, s, out); return;
        default: curvatureCore4Plain<true, true>(g, h, s, out); return;
    }
}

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
    const double g2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];  // as in curvatureCore
    const double gradMag = std::sqrt(g2);
    if (set.contains(Measure::GradMag)) v[componentOffset(Measure::GradMag)] = gradMag;
    if (!set.contains(Measure::Normal)) return out;
    if (!(gradMag > options.gradientThreshold) || !std::isfinite(gradMag)) {
        out.flags |= kSmallGradient;  // normal and curvature undefined: leave them 0
        return out;
    }
    const double s = static_cast<double>(static_cast<int>(inside));
    const double q = s * (1.0 / gradMag);
    const Eigen::Vector3d n(q * g[0], q * g[1], q * g[2]);  // n = s g/|g|, as in curvatureCore
    putVec(v + componentOffset(Measure::Normal), n);
    if (set.contains(Measure::NdotV)) {
        const double vn = view.norm();
        v[componentOffset(Measure::NdotV)] = vn > 0.0 ? n.dot(view) / vn : 0.0;
    }
    if (set.maxNeed() != Need::Hessian || !sample.hessian.allFinite()) return out;
    double gs[3], hs[6];
    for (int i = 0; i < 3; ++i) gs[i] = g[i];
    for (int i = 0; i < 3; ++i) {
        for (int j = i; j < 3; ++j) hs[kSym[i][j]] = sample.hessian(i, j);
    }
    Core<double> c;
    switch ((set.contains(Measure::Flowline) ? 1 : 0) | (set.contains(Measure::Total) ? 2 : 0)) {
        case 0: curvatureCore<double, false, false>(gs, hs, s, c); break;
        case 1: curvatureCore<double, true, false>(gs, hs, s, c); break;
        case 2: curvatureCore<double, false, true>(gs, hs, s, c); break;
        default: curvatureCore<double, true, true>(gs, hs, s, c); break;
    }
    if (set.contains(Measure::Flowline)) v[componentOffset(Measure::Flowline)] = c.flow;
    if (!set.contains(Measure::GeometryTensor)) return out;
    double* gt = v + componentOffset(Measure::GeometryTensor);
    for (int k = 0; k < 6; ++k) gt[k] = c.G[k];
    const double k1 = c.k1, k2 = c.k2;
    v[componentOffset(Measure::K1)] = k1;
    v[componentOffset(Measure::K2)] = k2;
    if (set.contains(Measure::Mean)) v[componentOffset(Measure::Mean)] = 0.5 * (k1 + k2);
    if (set.contains(Measure::Gauss)) v[componentOffset(Measure::Gauss)] = k1 * k2;
    if (set.contains(Measure::Total)) v[componentOffset(Measure::Total)] = std::sqrt(c.F2);
    if (set.contains(Measure::Curvedness)) {
        v[componentOffset(Measure::Curvedness)] = std::sqrt(0.5 * (k1 * k1 + k2 * k2));
    }
    if (set.contains(Measure::ShapeIndex) || set.contains(Measure::Dir1) ||
        set.contains(Measure::Dir2) || set.contains(Measure::View)) {
        Curvature cv;
        cv.valid = true;
        cv.gradMag = gradMag;
        cv.normal = n;
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) cv.geometryTensor(i, j) = c.G[kSym[i][j]];
        }
        cv.k1 = k1;
        cv.k2 = k2;
        if (set.contains(Measure::ShapeIndex)) v[componentOffset(Measure::ShapeIndex)] = cv.shapeIndex();
        if (set.contains(Measure::View)) v[componentOffset(Measure::View)] = viewCurvature(cv, view);
        if (set.contains(Measure::Dir1) || set.contains(Measure::Dir2)) {
            Eigen::Vector3d d1, d2;
            principalDirections(cv, d1, d2);
            putVec(v + componentOffset(Measure::Dir1), d1);
            putVec(v + componentOffset(Measure::Dir2), d2);
        }
    }
    return out;
}

namespace {

/// Whether evaluateRows can take the batched path for this set: curvature asked (so the
/// normal and the Hessian are in the set), nothing that needs the view or an eigenvector.
bool batchable(const MeasureSet& set) {
    const std::uint32_t excluded = bit(Measure::View) | bit(Measure::NdotV) | bit(Measure::Dir1) |
                                   bit(Measure::Dir2) | bit(Measure::ShapeIndex);
    return (set.closedBits() & excluded) == 0 && set.maxNeed() == Need::Hessian &&
           (set.contains(Measure::GeometryTensor) || set.contains(Measure::Flowline));
}

}  // namespace

namespace {
/// The lanes one by one through evaluate() (sets or counts the vectors do not cover).
void evaluateLanes(const SampleBlock& block, const MeasureSet& set, Inside inside,
                   const Eigen::Vector3d& view, const EvaluateOptions& options,
                   double* const* rows) {
    for (int l = 0; l < block.count; ++l) {
        const MeasureValues mv = evaluate(block.sample(l), set, inside, view, options);
        double* row = rows[l];
        for (Measure m : set.askedList()) {
            const double* c = mv.components(m);
            for (int k = 0, nc = componentCount(m); k < nc; ++k) *row++ = c[k];
        }
        *row = static_cast<double>(mv.flags);
    }
}
}  // namespace

void evaluateRows(const Sample* samples, int count, const MeasureSet& set, Inside inside,
                  const Eigen::Vector3d& view, const EvaluateOptions& options,
                  double* const* rows) {
    for (int first = 0; first < count; first += SampleBlock::kLanes) {
        SampleBlock block;
        block.count = std::min(SampleBlock::kLanes, count - first);
        for (int l = 0; l < block.count; ++l) block.set(l, samples[first + l]);
        evaluateBlock(block, set, inside, view, options, rows + first);
    }
}

void evaluateBlock(const SampleBlock& block, const MeasureSet& set, Inside inside,
                   const Eigen::Vector3d& view, const EvaluateOptions& options,
                   double* const* rows) {
    if (block.count != SampleBlock::kLanes || !batchable(set)) {
        evaluateLanes(block, set, inside, view, options, rows);
        return;
    }
    static_assert(SampleBlock::kLanes == 4, "a block's lanes are one V4");
    V4 g[3], h[6];
    for (int i = 0; i < 3; ++i) std::memcpy(&g[i], block.gradient[i], sizeof(V4));
    for (int k = 0; k < 6; ++k) std::memcpy(&h[k], block.hessian[k], sizeof(V4));
    Core<V4> c;
    const double s = static_cast<double>(static_cast<int>(inside));
    curvatureCore4(set, g, h, s, c);
    // the Hessian's lanes that are finite (evaluate() skips curvature elsewhere)
    bool hessianFinite[4];
    for (int l = 0; l < 4; ++l) {
        bool finite = true;
        for (int k = 0; k < 6; ++k) finite &= std::isfinite(block.hessian[k][l]);
        hessianFinite[l] = finite;
    }
    const std::vector<Measure>& asked = set.askedList();
    for (int l = 0; l < 4; ++l) {
        const double gm = c.gm[l];
        const bool normalOk = gm > options.gradientThreshold && std::isfinite(gm);
        const bool curvOk = normalOk && hessianFinite[l];
        const double k1 = curvOk ? c.k1[l] : 0.0, k2 = curvOk ? c.k2[l] : 0.0;
        double* row = rows[l];
        for (Measure m : asked) {
            switch (m) {
                case Measure::Value: *row++ = block.value[l]; break;
                case Measure::Gradient:
                    for (int i = 0; i < 3; ++i) *row++ = block.gradient[i][l];
                    break;
                case Measure::GradMag: *row++ = gm; break;
                case Measure::Normal:
                    for (int i = 0; i < 3; ++i) *row++ = normalOk ? c.n[i][l] : 0.0;
                    break;
                case Measure::Hessian:
                    for (int k = 0; k < 6; ++k) *row++ = block.hessian[k][l];
                    break;
                case Measure::GeometryTensor:
                    for (int k = 0; k < 6; ++k) *row++ = curvOk ? c.G[k][l] : 0.0;
                    break;
                case Measure::K1: *row++ = k1; break;
                case Measure::K2: *row++ = k2; break;
                case Measure::Mean: *row++ = 0.5 * (k1 + k2); break;
                case Measure::Gauss: *row++ = k1 * k2; break;
                case Measure::Total: *row++ = curvOk ? std::sqrt(c.F2[l]) : 0.0; break;
                case Measure::Flowline: *row++ = curvOk ? c.flow[l] : 0.0; break;
                case Measure::Curvedness: *row++ = std::sqrt(0.5 * (k1 * k1 + k2 * k2)); break;
                default: *row++ = 0.0; break;  // not batchable: never reached
            }
        }
        *row = static_cast<double>(block.flags[l] | (normalOk ? 0u : kSmallGradient));
    }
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
