// SPDX-License-Identifier: Apache-2.0
#include "render/transfer.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"

namespace curvflow::render {

using curvature::Measure;
using curvature::MeasureValues;
using json = nlohmann::json;

namespace {

double clamp01(double x) { return x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x); }
double smoothstep(double e0, double e1, double x) {
    const double t = clamp01((x - e0) / (e1 - e0));
    return t * t * (3.0 - 2.0 * t);
}

void checkAxis(const Axis& a, int n) {
    CF_CHECK(ConfigError, n >= 2, "a transfer table axis on '", curvature::name(a.measure),
             "' needs at least 2 nodes, got ", n);
    CF_CHECK(ConfigError, std::isfinite(a.lo) && std::isfinite(a.hi) && a.lo < a.hi,
             "transfer table axis on '", curvature::name(a.measure), "' has range [", a.lo, ", ",
             a.hi, "]: it must be finite with lo < hi");
    CF_CHECK(ConfigError, curvature::componentCount(a.measure) == 1, "transfer table axis '",
             curvature::name(a.measure), "' is not a scalar measure");
}

/// Piecewise-linear control points (position in [0,1], rgb).
struct ControlPoint {
    double x, r, g, b;
};

std::vector<ControlPoint> colormapPoints(std::string_view name) {
    if (name == "diverging" || name == "magenta-green") {
        // Fig. 1: magenta negative, white zero, green positive.
        return {{0.0, 0.70, 0.00, 0.60}, {0.25, 0.93, 0.45, 0.88}, {0.5, 1.0, 1.0, 1.0},
                {0.75, 0.50, 0.87, 0.45}, {1.0, 0.00, 0.55, 0.08}};
    }
    if (name == "sequential" || name == "viridis") {
        return {{0.0, 0.267, 0.005, 0.329}, {0.1, 0.283, 0.141, 0.458},
                {0.2, 0.254, 0.265, 0.530}, {0.3, 0.207, 0.372, 0.553},
                {0.4, 0.164, 0.471, 0.558}, {0.5, 0.128, 0.567, 0.551},
                {0.6, 0.135, 0.659, 0.518}, {0.7, 0.267, 0.749, 0.441},
                {0.8, 0.478, 0.821, 0.318}, {0.9, 0.741, 0.873, 0.150},
                {1.0, 0.993, 0.906, 0.144}};
    }
    if (name == "gray" || name == "grey") return {{0.0, 0, 0, 0}, {1.0, 1, 1, 1}};
    if (name == "white") return {{0.0, 1, 1, 1}, {1.0, 1, 1, 1}};
    throw ConfigError(detail::concat("unknown colormap '", name,
                                     "' (known: diverging, sequential, viridis, gray, white)"));
}

Eigen::Vector3d evalPoints(const std::vector<ControlPoint>& pts, double x) {
    x = clamp01(x);
    for (std::size_t i = 1; i < pts.size(); ++i) {
        if (x <= pts[i].x || i + 1 == pts.size()) {
            const ControlPoint &a = pts[i - 1], &b = pts[i];
            const double f = clamp01((x - a.x) / (b.x - a.x));
            return {a.r + f * (b.r - a.r), a.g + f * (b.g - a.g), a.b + f * (b.b - a.b)};
        }
    }
    return {pts[0].r, pts[0].g, pts[0].b};
}

Eigen::Vector3d jsonRgb(const json& j, const char* what) {
    CF_CHECK(ConfigError, j.is_array() && j.size() == 3, "transfer JSON: '", what,
             "' must be [r, g, b]");
    return {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()};
}

Axis jsonAxis(const json& j) {
    CF_CHECK(ConfigError, j.is_object() && j.contains("measure") && j.contains("range"),
             "transfer JSON: an axis is {\"measure\": NAME, \"range\": [lo, hi]}");
    const auto& r = j.at("range");
    CF_CHECK(ConfigError, r.is_array() && r.size() == 2, "transfer JSON: range must be [lo, hi]");
    return {curvature::parseMeasure(j.at("measure").get<std::string>()), r[0].get<double>(),
            r[1].get<double>()};
}

Table jsonTable(const json& j, int defaultChannels) {
    CF_CHECK(ConfigError, j.contains("axes") && j.at("axes").is_array(),
             "transfer JSON: a table needs \"axes\": [{measure, range}, ...]");
    const auto& axes = j.at("axes");
    const int channels = j.value("channels", defaultChannels);
    std::vector<double> data = j.at("data").get<std::vector<double>>();
    std::vector<int> size;
    if (j.contains("size")) size = j.at("size").get<std::vector<int>>();
    if (axes.size() == 1) {
        const int n = size.empty() ? static_cast<int>(data.size()) / std::max(channels, 1)
                                   : size[0];
        return Table::make1D(jsonAxis(axes[0]), n, channels, std::move(data));
    }
    CF_CHECK(ConfigError, axes.size() == 2 && size.size() == 2,
             "transfer JSON: a 2D table needs 2 axes and \"size\": [na, nb]");
    return Table::make2D(jsonAxis(axes[0]), jsonAxis(axes[1]), size[0], size[1], channels,
                         std::move(data));
}

json tableJson(const Table& t) {
    json axes = json::array();
    for (int i = 0; i < t.dimension(); ++i) {
        axes.push_back({{"measure", std::string(curvature::name(t.axis(i).measure))},
                        {"range", {t.axis(i).lo, t.axis(i).hi}}});
    }
    json size = json::array();
    for (int i = 0; i < t.dimension(); ++i) size.push_back(t.size(i));
    return {{"axes", axes}, {"size", size}, {"channels", t.channels()}, {"data", t.data()}};
}

Blend parseBlend(const json& j, Blend dflt) {
    if (!j.contains("blend")) return dflt;
    const std::string b = j.at("blend").get<std::string>();
    if (b == "multiply") return Blend::Multiply;
    if (b == "over") return Blend::Over;
    throw ConfigError("transfer JSON: blend must be \"multiply\" or \"over\", got '" + b + "'");
}

void addPresetStages(TransferFunction& tf, std::string_view name, double scale, double thickness);

void parseColorStage(TransferFunction& tf, const json& j) {
    CF_CHECK(ConfigError, j.is_object(), "transfer JSON: each colour stage is an object");
    if (j.contains("preset")) {
        addPresetStages(tf, j.at("preset").get<std::string>(), j.value("scale", 1.0),
                        j.value("thickness-voxels", 1.0));
        return;
    }
    Stage s;
    s.origin = j.dump();
    if (j.contains("colormap")) {
        const auto& r = j.at("range");
        s.table = colormapTable(j.at("colormap").get<std::string>(),
                                curvature::parseMeasure(j.at("measure").get<std::string>()),
                                r.at(0).get<double>(), r.at(1).get<double>());
        s.blend = parseBlend(j, Blend::Multiply);
    } else if (j.contains("table")) {
        s.table = jsonTable(j.at("table"), 3);
        CF_CHECK(ConfigError, s.table.channels() == 3 || s.table.channels() == 4,
                 "transfer JSON: a colour table has 3 (rgb) or 4 (rgb + coverage) channels");
        s.blend = parseBlend(j, s.table.channels() == 4 ? Blend::Over : Blend::Multiply);
        s.origin.clear();
    } else if (j.contains("iso-contours")) {
        const json& c = j.at("iso-contours");
        s.kind = Stage::Kind::IsoContours;
        s.blend = Blend::Over;
        s.measure = curvature::parseMeasure(c.at("measure").get<std::string>());
        s.spacing = c.at("spacing").get<double>();
        s.width = c.value("width", 0.1 * s.spacing);
        if (c.contains("color")) s.lineColor = jsonRgb(c.at("color"), "color");
        if (c.contains("zero-color")) s.zeroColor = jsonRgb(c.at("zero-color"), "zero-color");
    } else if (j.contains("thickness-contours")) {
        const json& c = j.at("thickness-contours");
        s.kind = Stage::Kind::ThicknessContours;
        s.blend = Blend::Over;
        s.thicknessVoxels = c.value("thickness-voxels", 1.0);
        if (c.contains("color")) s.lineColor = jsonRgb(c.at("color"), "color");
    } else if (j.contains("ridge-valley")) {
        const json& c = j.at("ridge-valley");
        s.kind = Stage::Kind::RidgeValley;
        s.blend = Blend::Over;
        s.scale = c.at("scale").get<double>();
        s.strength = c.value("strength", 0.7);
    } else {
        throw ConfigError("transfer JSON: a colour stage is one of {colormap, table, "
                          "iso-contours, thickness-contours, ridge-valley, preset}, got " +
                          j.dump());
    }
    tf.addColor(std::move(s));
}

void parseOpacityStage(TransferFunction& tf, const json& j) {
    Stage s;
    if (j.contains("levoy")) {
        const json& c = j.at("levoy");
        s.kind = Stage::Kind::LevoyOpacity;
        s.iso = c.at("iso").get<double>();
        s.widthVoxels = c.value("width-voxels", 1.0);
        s.alphaMax = c.value("alpha", 1.0);
    } else if (j.contains("table")) {
        s.kind = Stage::Kind::OpacityTable;
        s.table = jsonTable(j.at("table"), 1);
        CF_CHECK(ConfigError, s.table.channels() == 1,
                 "transfer JSON: an opacity table has 1 channel");
    } else {
        throw ConfigError("transfer JSON: an opacity stage is {levoy: ...} or {table: ...}, got " +
                          j.dump());
    }
    tf.addOpacity(std::move(s));
}

Stage isoContours(Measure m, double spacing, double width) {
    Stage s;
    s.kind = Stage::Kind::IsoContours;
    s.blend = Blend::Over;
    s.measure = m;
    s.spacing = spacing;
    s.width = width;
    s.origin = json{{"iso-contours",
                     {{"measure", std::string(curvature::name(m))},
                      {"spacing", spacing},
                      {"width", width}}}}
                   .dump();
    return s;
}

Stage thicknessStage(double t) {
    Stage s;
    s.kind = Stage::Kind::ThicknessContours;
    s.blend = Blend::Over;
    s.thicknessVoxels = t;
    s.origin = json{{"thickness-contours", {{"thickness-voxels", t}}}}.dump();
    return s;
}

Stage ridgeValleyStage(double scale) {
    Stage s;
    s.kind = Stage::Kind::RidgeValley;
    s.blend = Blend::Over;
    s.scale = scale;
    s.origin = json{{"ridge-valley", {{"scale", scale}, {"strength", s.strength}}}}.dump();
    return s;
}

/// Fig. 8: hue by the shape index of (k1, k2), saturation by curvedness / scale.
Table k1k2Table(double scale) {
    const int n = 129;
    const std::vector<ControlPoint> hue = {{0.0, 0.10, 0.30, 0.95},   // cup (concave): blue
                                           {0.25, 0.15, 0.80, 0.85},  // rut (valley): cyan
                                           {0.5, 0.95, 0.85, 0.15},   // saddle: yellow
                                           {0.75, 1.00, 0.50, 0.10},  // ridge: orange
                                           {1.0, 0.85, 0.08, 0.10}};  // cap (convex): red
    std::vector<double> data(std::size_t(n) * n * 3);
    for (int j = 0; j < n; ++j) {
        for (int i = 0; i < n; ++i) {
            double a = -scale + 2.0 * scale * i / (n - 1), b = -scale + 2.0 * scale * j / (n - 1);
            const double k1 = std::max(a, b), k2 = std::min(a, b);
            const double si = (k1 == k2) ? (k1 > 0 ? 1.0 : (k1 < 0 ? -1.0 : 0.0))
                                         : (2.0 / M_PI) * std::atan((k1 + k2) / (k1 - k2));
            const double c = std::sqrt(0.5 * (k1 * k1 + k2 * k2));
            const double sat = smoothstep(0.0, scale, c);
            const Eigen::Vector3d h = evalPoints(hue, 0.5 * (si + 1.0));
            const Eigen::Vector3d rgb = Eigen::Vector3d::Ones() + sat * (h - Eigen::Vector3d::Ones());
            for (int ch = 0; ch < 3; ++ch) data[(std::size_t(j) * n + i) * 3 + ch] = rgb[ch];
        }
    }
    return Table::make2D({Measure::K1, -scale, scale}, {Measure::K2, -scale, scale}, n, n, 3,
                         std::move(data));
}

void addPresetStages(TransferFunction& tf, std::string_view name, double scale, double thickness) {
    CF_CHECK(ConfigError, std::isfinite(scale) && scale > 0.0, "preset '", name,
             "' needs a positive curvature scale (1/world units), got ", scale,
             " [hint: --range or \"scale\"]");
    const json origin = {{"preset", std::string(name)}, {"scale", scale},
                         {"thickness-voxels", thickness}};
    auto fig1 = [&](Measure m, double s) {
        Stage c;
        c.table = colormapTable("diverging", m, -s, s);
        c.origin = json{{"colormap", "diverging"},
                        {"measure", std::string(curvature::name(m))},
                        {"range", {-s, s}}}
                       .dump();
        tf.addColor(std::move(c));
        tf.addColor(isoContours(m, 0.25 * s, 0.025 * s));
    };
    if (name == "k1" || name == "k2" || name == "mean") {
        fig1(curvature::parseMeasure(name), scale);
    } else if (name == "gauss") {
        fig1(Measure::Gauss, scale * scale);
    } else if (name == "total" || name == "flowline" || name == "curvedness") {
        Stage c;
        const Measure m = curvature::parseMeasure(name);
        c.table = colormapTable("viridis", m, 0.0, scale);
        c.origin = json{{"colormap", "viridis"},
                        {"measure", std::string(name)},
                        {"range", {0.0, scale}}}
                       .dump();
        tf.addColor(std::move(c));
    } else if (name == "k1k2") {
        Stage c;
        c.table = k1k2Table(scale);
        c.origin = origin.dump();
        tf.addColor(std::move(c));
    } else if (name == "contours") {
        tf.addColor(thicknessStage(thickness));
    } else if (name == "k1k2-contours") {
        addPresetStages(tf, "k1k2", scale, thickness);
        tf.addColor(thicknessStage(thickness));
    } else if (name == "npr") {
        // Fig. 9: Gooch (the renderer's shading) x contours x ridge/valley emphasis.
        tf.addColor(ridgeValleyStage(scale));
        tf.addColor(thicknessStage(thickness));
    } else if (name == "total-contours") {
        addPresetStages(tf, "total", scale, thickness);
        tf.addColor(thicknessStage(thickness));
    } else {
        std::string all;
        for (const auto& n : TransferFunction::presetNames()) all += (all.empty() ? "" : ", ") + n;
        throw ConfigError(detail::concat("unknown transfer-function preset '", name,
                                         "' (known: ", all, ")"));
    }
}

}  // namespace

// ---- Table ----

Table Table::make1D(const Axis& a, int n, int channels, std::vector<double> data) {
    checkAxis(a, n);
    CF_CHECK(ConfigError, channels >= 1 && channels <= 4, "table channels must be 1..4, got ",
             channels);
    CF_CHECK(ConfigError, data.size() == std::size_t(n) * channels, "1D table on '",
             curvature::name(a.measure), "' with ", n, " nodes x ", channels,
             " channels needs ", n * channels, " values, got ", data.size());
    for (double d : data) CF_CHECK(ConfigError, std::isfinite(d), "table values must be finite");
    Table t;
    t.mDim = 1;
    t.mChannels = channels;
    t.mAxis[0] = a;
    t.mAxis[1] = a;
    t.mN[0] = n;
    t.mData = std::move(data);
    t.buildPrefix();
    return t;
}

Table Table::make2D(const Axis& a, const Axis& b, int na, int nb, int channels,
                    std::vector<double> data) {
    checkAxis(a, na);
    checkAxis(b, nb);
    CF_CHECK(ConfigError, channels >= 1 && channels <= 4, "table channels must be 1..4, got ",
             channels);
    CF_CHECK(ConfigError, data.size() == std::size_t(na) * nb * channels, "2D table on (",
             curvature::name(a.measure), ", ", curvature::name(b.measure), ") of ", na, "x", nb,
             " nodes x ", channels, " channels needs ", std::size_t(na) * nb * channels,
             " values, got ", data.size());
    for (double d : data) CF_CHECK(ConfigError, std::isfinite(d), "table values must be finite");
    Table t;
    t.mDim = 2;
    t.mChannels = channels;
    t.mAxis[0] = a;
    t.mAxis[1] = b;
    t.mN[0] = na;
    t.mN[1] = nb;
    t.mData = std::move(data);
    t.buildPrefix();
    return t;
}

void Table::buildPrefix() {
    for (int a = 0; a < mDim; ++a) {
        const int n = mN[a], other = mDim == 2 ? mN[1 - a] : 1;
        mPositive[a].assign(std::size_t(n) + 1, 0);
        for (int k = 0; k < n; ++k) {
            bool positive = false;
            for (int o = 0; o < other && !positive; ++o) {
                const int i = a == 0 ? k : o, j = a == 0 ? o : k;
                positive = mData[(std::size_t(j) * mN[0] + i) * mChannels] > 0.0;
            }
            mPositive[a][k + 1] = mPositive[a][k] + (positive ? 1 : 0);
        }
    }
}

bool Table::nonPositiveOver(int a, double lo, double hi) const {
    if (a < 0 || a >= mDim || !(lo <= hi)) return false;
    const Axis& ax = mAxis[a];
    const int n = mN[a];
    // node coordinates of lo and hi, clamped as lookup() clamps: a lookup at node coordinate
    // u weighs nodes floor(u) and ceil(u) only (the other node of its cell gets weight 0), so
    // nodes floor(u_lo) .. ceil(u_hi) are all that values in [lo, hi] can see
    const auto node = [&](double x) {
        double u = (x - ax.lo) / (ax.hi - ax.lo) * (n - 1);
        if (!(u > 0.0)) u = 0.0;
        if (u > n - 1) u = n - 1;
        return u;
    };
    const int i0 = static_cast<int>(std::floor(node(lo)));
    const int i1 = static_cast<int>(std::ceil(node(hi)));
    return mPositive[a][i1 + 1] - mPositive[a][i0] == 0;
}

namespace {
/// Node index and fraction of a clamped coordinate on an axis of n nodes.
inline void cell(double x, double lo, double hi, int n, int& i, double& f) {
    double u = (x - lo) / (hi - lo) * (n - 1);
    if (!(u > 0.0)) u = 0.0;  // also maps NaN to the first node
    if (u > n - 1) u = n - 1;
    i = static_cast<int>(u);
    if (i > n - 2) i = n - 2;
    f = u - i;
}
}  // namespace

void Table::lookup(double s, double u, double* out) const {
    const int c = mChannels;
    int i;
    double f;
    cell(s, mAxis[0].lo, mAxis[0].hi, mN[0], i, f);
    if (mDim == 1) {
        const double* p = mData.data() + std::size_t(i) * c;
        for (int k = 0; k < c; ++k) out[k] = (1.0 - f) * p[k] + f * p[c + k];
        return;
    }
    int j;
    double g;
    cell(u, mAxis[1].lo, mAxis[1].hi, mN[1], j, g);
    const double* p0 = mData.data() + (std::size_t(j) * mN[0] + i) * c;
    const double* p1 = p0 + std::size_t(mN[0]) * c;
    for (int k = 0; k < c; ++k) {
        const double a = (1.0 - f) * p0[k] + f * p0[c + k];
        const double b = (1.0 - f) * p1[k] + f * p1[c + k];
        out[k] = (1.0 - g) * a + g * b;
    }
}

// ---- colormaps and Eq. 5 ----

std::vector<std::string> colormapNames() { return {"diverging", "viridis", "sequential", "gray", "white"}; }

Table colormapTable(std::string_view name, Measure m, double lo, double hi, int nodes) {
    if (name == "auto") name = (lo < 0.0 && hi > 0.0) ? "diverging" : "viridis";
    const std::vector<ControlPoint> pts = colormapPoints(name);
    std::vector<double> data(std::size_t(nodes) * 3);
    for (int i = 0; i < nodes; ++i) {
        const Eigen::Vector3d c = evalPoints(pts, double(i) / (nodes - 1));
        for (int k = 0; k < 3; ++k) data[std::size_t(i) * 3 + k] = c[k];
    }
    return Table::make1D({m, lo, hi}, nodes, 3, std::move(data));
}

double thicknessContour(double kv, double ndotv, double thicknessWorld) {
    // Eq. 5: contour where |v.n| <= sqrt(T kv (2 - T kv)), kv clamped to 1/T.
    const double tk = std::clamp(thicknessWorld * kv, 0.0, 1.0);
    return std::abs(ndotv) <= std::sqrt(tk * (2.0 - tk)) ? 1.0 : 0.0;
}

// ---- TransferFunction ----

TransferFunction TransferFunction::colorBy(Measure m, double lo, double hi,
                                           std::string_view colormap) {
    CF_CHECK(ConfigError, std::isfinite(lo) && std::isfinite(hi) && lo < hi,
             "colour range for '", curvature::name(m), "' must be finite with lo < hi, got [", lo,
             ", ", hi, "] [hint: --range lo,hi]");
    CF_CHECK(ConfigError, curvature::componentCount(m) == 1, "cannot colour by '",
             curvature::name(m), "': not a scalar measure");
    TransferFunction tf;
    Stage s;
    s.table = colormapTable(colormap, m, lo, hi);
    s.origin = json{{"colormap", std::string(colormap)},
                    {"measure", std::string(curvature::name(m))},
                    {"range", {lo, hi}}}
                   .dump();
    tf.addColor(std::move(s));
    return tf;
}

std::vector<std::string> TransferFunction::presetNames() {
    return {"k1",    "k2",       "mean",       "gauss",          "total",
            "flowline", "curvedness", "k1k2",  "contours", "k1k2-contours",
            "npr",   "total-contours"};
}

TransferFunction TransferFunction::preset(std::string_view name, double scale,
                                          double thicknessVoxels) {
    TransferFunction tf;
    addPresetStages(tf, name, scale, thicknessVoxels);
    return tf;
}

TransferFunction TransferFunction::fromJson(const std::string& text) {
    json j;
    try {
        j = json::parse(text);
    } catch (const json::exception& e) {
        throw ConfigError(std::string("transfer JSON does not parse: ") + e.what());
    }
    TransferFunction tf;
    try {
        CF_CHECK(ConfigError, j.is_object(),
                 "transfer JSON must be an object {\"color\": [...], \"opacity\": [...]}");
        if (j.contains("preset")) parseColorStage(tf, j);
        if (j.contains("color")) {
            const json& c = j.at("color");
            if (c.is_array()) {
                for (const json& s : c) parseColorStage(tf, s);
            } else {
                parseColorStage(tf, c);
            }
        }
        if (j.contains("opacity")) {
            const json& o = j.at("opacity");
            if (o.is_array()) {
                for (const json& s : o) parseOpacityStage(tf, s);
            } else {
                parseOpacityStage(tf, o);
            }
        }
    } catch (const json::exception& e) {
        throw ConfigError(std::string("transfer JSON: ") + e.what() +
                          " [hint: see docs/render.md for the format]");
    }
    return tf;
}

TransferFunction TransferFunction::fromJsonFile(const std::filesystem::path& path) {
    try {
        return fromJson(readFile(path));
    } catch (const ConfigError& e) {
        throw ConfigError(path.string() + ": " + e.what());
    }
}

std::string TransferFunction::toJson() const {
    json color = json::array(), opacity = json::array();
    for (const Stage& s : mColor) {
        if (!s.origin.empty()) {
            color.push_back(json::parse(s.origin));
        } else {
            json t = {{"table", tableJson(s.table)},
                      {"blend", s.blend == Blend::Over ? "over" : "multiply"}};
            color.push_back(t);
        }
    }
    for (const Stage& s : mOpacity) {
        if (s.kind == Stage::Kind::LevoyOpacity) {
            opacity.push_back({{"levoy",
                                {{"iso", s.iso},
                                 {"width-voxels", s.widthVoxels},
                                 {"alpha", s.alphaMax}}}});
        } else {
            opacity.push_back({{"table", tableJson(s.table)}});
        }
    }
    return json{{"color", color}, {"opacity", opacity}}.dump();
}

TransferFunction& TransferFunction::addColor(Stage s) {
    if (s.kind == Stage::Kind::ColorTable) {
        CF_CHECK(ConfigError, s.table.dimension() >= 1 &&
                                  (s.table.channels() == 3 || s.table.channels() == 4),
                 "a colour table stage needs a 1D or 2D table of 3 or 4 channels");
    } else if (s.kind == Stage::Kind::IsoContours) {
        CF_CHECK(ConfigError, s.spacing > 0.0 && s.width > 0.0 && s.width < s.spacing,
                 "iso-contours on '", curvature::name(s.measure),
                 "' need 0 < width < spacing, got spacing ", s.spacing, " width ", s.width);
    } else if (s.kind == Stage::Kind::ThicknessContours) {
        CF_CHECK(ConfigError, s.thicknessVoxels > 0.0 && std::isfinite(s.thicknessVoxels),
                 "contour thickness must be positive (voxels), got ", s.thicknessVoxels);
    } else if (s.kind == Stage::Kind::RidgeValley) {
        CF_CHECK(ConfigError, s.scale > 0.0 && std::isfinite(s.scale),
                 "ridge/valley emphasis needs a positive curvature scale, got ", s.scale);
    } else {
        throw ConfigError("an opacity stage was given as a colour stage");
    }
    mColor.push_back(std::move(s));
    return *this;
}

TransferFunction& TransferFunction::addOpacity(Stage s) {
    if (s.kind == Stage::Kind::OpacityTable) {
        CF_CHECK(ConfigError, s.table.dimension() >= 1 && s.table.channels() == 1,
                 "an opacity table stage needs a 1D or 2D table of 1 channel");
    } else if (s.kind == Stage::Kind::LevoyOpacity) {
        CF_CHECK(ConfigError, s.widthVoxels > 0.0 && s.alphaMax >= 0.0 && s.alphaMax <= 1.0,
                 "Levoy opacity needs width-voxels > 0 and alpha in [0, 1]");
    } else {
        throw ConfigError("a colour stage was given as an opacity stage");
    }
    mOpacity.push_back(std::move(s));
    return *this;
}

curvature::MeasureSet TransferFunction::measures() const {
    curvature::MeasureSet set;
    auto addTable = [&](const Table& t) {
        for (int i = 0; i < t.dimension(); ++i) set.add(t.axis(i).measure);
    };
    for (const Stage& s : mColor) {
        switch (s.kind) {
            case Stage::Kind::ColorTable: addTable(s.table); break;
            case Stage::Kind::IsoContours: set.add(s.measure); break;
            case Stage::Kind::ThicknessContours: set.add(Measure::View).add(Measure::NdotV); break;
            case Stage::Kind::RidgeValley: set.add(Measure::K1).add(Measure::K2); break;
            default: break;
        }
    }
    for (const Stage& s : mOpacity) {
        if (s.kind == Stage::Kind::OpacityTable) addTable(s.table);
        if (s.kind == Stage::Kind::LevoyOpacity) set.add(Measure::Value).add(Measure::GradMag);
    }
    return set;
}


void TransferFunction::prepare(double voxelSizeWorld, double stepWorld, double refStepWorld) {
    CF_CHECK(ConfigError, voxelSizeWorld > 0.0 && stepWorld > 0.0 && refStepWorld > 0.0,
             "transfer prepare needs positive voxel size, step and reference step");
    mVoxelSizeWorld = voxelSizeWorld;
    mStepRatio = stepWorld / refStepWorld;
    for (Stage& s : mColor) {
        if (s.kind == Stage::Kind::ThicknessContours) {
            s.width = s.thicknessVoxels * voxelSizeWorld;  // T in world units for color()
        } else if (s.kind == Stage::Kind::RidgeValley) {
            // e(k1, k2): white coverage on ridges (k1 >> 0), black on valleys (k2 << 0).
            const int n = 97;
            std::vector<double> data(std::size_t(n) * n * 4);
            for (int j = 0; j < n; ++j) {
                for (int i = 0; i < n; ++i) {
                    const double k1 = -2 * s.scale + 4 * s.scale * i / (n - 1);
                    const double k2 = -2 * s.scale + 4 * s.scale * j / (n - 1);
                    const double ridge = s.strength * smoothstep(0.25 * s.scale, s.scale, k1);
                    const double valley = s.strength * smoothstep(0.25 * s.scale, s.scale, -k2);
                    double* p = &data[(std::size_t(j) * n + i) * 4];
                    const double v = ridge >= valley ? 1.0 : 0.0;
                    p[0] = p[1] = p[2] = v;
                    p[3] = std::max(ridge, valley);
                }
            }
            s.table = Table::make2D({Measure::K1, -2 * s.scale, 2 * s.scale},
                                    {Measure::K2, -2 * s.scale, 2 * s.scale}, n, n, 4,
                                    std::move(data));
        }
    }
}

Eigen::Vector3d TransferFunction::color(const MeasureValues& m) const {
    Eigen::Vector3d rgb(1.0, 1.0, 1.0);
    double out[4];
    for (const Stage& s : mColor) {
        switch (s.kind) {
            case Stage::Kind::ColorTable: {
                s.table.lookup(m, out);
                const Eigen::Vector3d c(out[0], out[1], out[2]);
                const double cover = s.table.channels() == 4 ? clamp01(out[3]) : 1.0;
                if (s.blend == Blend::Multiply) {
                    rgb = rgb.cwiseProduct(Eigen::Vector3d::Ones() + cover * (c - Eigen::Vector3d::Ones()));
                } else {
                    rgb += cover * (c - rgb);
                }
                break;
            }
            case Stage::Kind::IsoContours: {
                // Fig. 1: lines at measure = k * spacing; full coverage in the inner half width.
                const double v = m[s.measure];
                const double k = std::round(v / s.spacing);
                const double d = std::abs(v - k * s.spacing);
                const double cover = clamp01(2.0 * (1.0 - d / (0.5 * s.width)));
                const Eigen::Vector3d& c = (k == 0.0) ? s.zeroColor : s.lineColor;
                rgb += cover * (c - rgb);
                break;
            }
            case Stage::Kind::ThicknessContours: {
                // Eq. 5, evaluated exactly (a table over (kv, v.n) blurs its sqrt near kv = 0).
                if (thicknessContour(m[Measure::View], m[Measure::NdotV], s.width) > 0.0) {
                    rgb = s.lineColor;
                }
                break;
            }
            case Stage::Kind::RidgeValley: {
                s.table.lookup(m, out);
                const Eigen::Vector3d c(out[0], out[1], out[2]);
                rgb += clamp01(out[3]) * (c - rgb);
                break;
            }
            default: break;
        }
    }
    return rgb;
}

double TransferFunction::opacity(const MeasureValues& m) const {
    double a = 1.0, out[4];
    for (const Stage& s : mOpacity) {
        if (s.kind == Stage::Kind::OpacityTable) {
            s.table.lookup(m, out);
            a *= clamp01(out[0]);
        } else {
            // Levoy 1988: a ramp of width w |g| around the isovalue.
            const double g = m[Measure::GradMag] * s.widthVoxels * mVoxelSizeWorld;
            const double d = std::abs(m[Measure::Value] - s.iso);
            a *= g > 0.0 ? s.alphaMax * std::max(0.0, 1.0 - d / g) : (d == 0.0 ? s.alphaMax : 0.0);
        }
    }
    return a;
}

bool TransferFunction::opacityZeroOverValues(double lo, double hi) const {
    for (const Stage& s : mOpacity) {
        if (s.kind != Stage::Kind::OpacityTable) continue;
        for (int a = 0; a < s.table.dimension(); ++a) {
            if (s.table.axis(a).measure == Measure::Value && s.table.nonPositiveOver(a, lo, hi)) {
                return true;  // opacities multiply: one zero stage makes the sample transparent
            }
        }
    }
    return false;
}

double TransferFunction::correctedOpacity(const MeasureValues& m) const {
    const double a = opacity(m);
    if (a <= 0.0) return 0.0;
    if (a >= 1.0) return 1.0;
    return 1.0 - std::pow(1.0 - a, mStepRatio);  // opacity correction for the step length
}

}  // namespace curvflow::render
