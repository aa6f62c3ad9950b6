// SPDX-License-Identifier: Apache-2.0
#include "curvature/kernel.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <map>
#include <sstream>

#include "curvature/util/error.h"

namespace curvflow::curvature {

namespace {

/// Coefficients of P(a + s*u) in u, for P given by coefficients in its variable.
std::vector<double> composeLinear(const std::vector<double>& p, double a, double s) {
    const int n = static_cast<int>(p.size());
    std::vector<double> out(n, 0.0);
    // (a + s u)^i = sum_k C(i,k) a^(i-k) s^k u^k
    for (int i = 0; i < n; ++i) {
        double binom = 1.0;
        for (int k = 0; k <= i; ++k) {
            out[k] += p[i] * binom * std::pow(a, i - k) * std::pow(s, k);
            binom = binom * (i - k) / (k + 1);
        }
    }
    return out;
}

}  // namespace

/// Build an even kernel from polynomials in |x|: absPieces[m] holds the coefficients (in |x|,
/// lowest power first) valid on |x| in [m, m+1), m = 0 .. S/2-1.
Kernel1D evenKernelFromAbsPieces(int support, const std::vector<std::vector<double>>& absPieces,
                                 int derivativeOrder, std::string name) {
    CF_CHECK(ConfigError, static_cast<int>(absPieces.size()) == support / 2,
             "even kernel ", name, ": need ", support / 2, " pieces, got ", absPieces.size());
    int degree = 0;
    for (const auto& p : absPieces) degree = std::max(degree, static_cast<int>(p.size()) - 1);
    std::vector<double> coef(static_cast<std::size_t>(support) * (degree + 1), 0.0);
    for (int p = 0; p < support; ++p) {
        const int a = -support / 2 + p;
        std::vector<double> q;
        std::vector<double> piece = absPieces[a >= 0 ? a : -a - 1];
        piece.resize(degree + 1, 0.0);
        q = a >= 0 ? composeLinear(piece, a, 1.0) : composeLinear(piece, -a, -1.0);
        for (int i = 0; i <= degree; ++i) coef[p * (degree + 1) + i] = q[i];
    }
    return Kernel1D(support, degree, std::move(coef), derivativeOrder, std::move(name));
}

// ---- named base kernels: name -> factory(args after the first ':') ----
namespace {

using Factory = std::function<Kernel1D(const std::string& args)>;

void requireNoArgs(const std::string& name, const std::string& args) {
    CF_CHECK(ConfigError, args.empty(), "kernel '", name, "' takes no parameters, got '", args,
             "'");
}

const std::map<std::string, Factory>& baseKernels() {
    static const std::map<std::string, Factory> table = {
        {"tent",
         [](const std::string& args) {
             requireNoArgs("tent", args);
             return evenKernelFromAbsPieces(2, {{1.0, -1.0}}, 0, "tent");
         }},
        {"bspline3",
         [](const std::string& args) {
             requireNoArgs("bspline3", args);
             // |x|<1: (4 - 6x^2 + 3|x|^3)/6;  1<=|x|<2: (2-|x|)^3/6
             return evenKernelFromAbsPieces(
                 4, {{4.0 / 6, 0.0, -1.0, 0.5}, {8.0 / 6, -2.0, 1.0, -1.0 / 6}}, 0, "bspline3");
         }},
        {"ctmr",
         [](const std::string& args) {
             requireNoArgs("ctmr", args);
             // Catmull-Rom: |x|<1: 1 - 5/2 x^2 + 3/2 |x|^3;  1<=|x|<2: 2 - 4|x| + 5/2 x^2 - 1/2 |x|^3
             return evenKernelFromAbsPieces(4, {{1.0, 0.0, -2.5, 1.5}, {2.0, -4.0, 2.5, -0.5}},
                                            0, "ctmr");
         }},
    };
    return table;
}

std::string formatDouble(double v) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
}

/// Split a trailing ":dN" derivative suffix off a spec.
std::pair<std::string, int> splitDerivative(std::string_view spec) {
    const std::size_t pos = spec.rfind(":d");
    if (pos != std::string_view::npos && pos + 2 < spec.size()) {
        bool digits = true;
        for (std::size_t i = pos + 2; i < spec.size(); ++i) digits &= std::isdigit(spec[i]) != 0;
        if (digits) {
            return {std::string(spec.substr(0, pos)), std::atoi(std::string(spec.substr(pos + 2)).c_str())};
        }
    }
    return {std::string(spec), 0};
}

Kernel1D parseRawTable(const std::string& spec) {
    // poly:S,deg,d:c0 c1 c2 ...
    const std::string body = spec.substr(5);
    const std::size_t colon = body.find(':');
    CF_CHECK(ConfigError, colon != std::string::npos,
             "raw kernel spec '", spec, "': expected poly:S,deg,d:c0 c1 ...");
    int s = 0, deg = 0, d = 0;
    CF_CHECK(ConfigError, std::sscanf(body.substr(0, colon).c_str(), "%d,%d,%d", &s, &deg, &d) == 3,
             "raw kernel spec '", spec, "': header must be S,deg,derivativeOrder");
    std::istringstream in(body.substr(colon + 1));
    std::vector<double> coef;
    double c;
    while (in >> c) coef.push_back(c);
    return Kernel1D(s, deg, std::move(coef), d);
}

}  // namespace

Kernel1D::Kernel1D(int support, int degree, std::vector<double> coef, int derivativeOrder,
                   std::string name)
    : mSupport(support), mDegree(degree), mDerivative(derivativeOrder), mCoef(std::move(coef)),
      mName(std::move(name)) {
    CF_CHECK(ConfigError, support >= 2 && support % 2 == 0, "kernel support must be even and >= 2, got ",
             support);
    CF_CHECK(ConfigError, degree >= 0, "kernel degree must be >= 0, got ", degree);
    CF_CHECK(ConfigError, mCoef.size() == static_cast<std::size_t>(support) * (degree + 1),
             "kernel table has ", mCoef.size(), " coefficients, expected support*(degree+1) = ",
             support * (degree + 1));
    for (double v : mCoef) {
        CF_CHECK(ConfigError, std::isfinite(v), "kernel table holds a non-finite coefficient");
    }
}

Kernel1D Kernel1D::fromSpec(std::string_view spec) {
    if (spec.substr(0, 5) == "poly:") return parseRawTable(std::string(spec));
    auto [base, order] = splitDerivative(spec);
    const std::size_t colon = base.find(':');
    const std::string name = base.substr(0, colon);
    const std::string args = colon == std::string::npos ? std::string() : base.substr(colon + 1);
    const auto& table = baseKernels();
    auto it = table.find(name);
    if (it == table.end()) {
        std::string known;
        for (const auto& kv : table) known += (known.empty() ? "" : ", ") + kv.first;
        throw ConfigError(detail::concat("unknown kernel '", spec, "'; known kernels: ", known,
                                         " (append :d1 or :d2 for derivatives, or poly:S,deg,d:coefs)"));
    }
    Kernel1D k = it->second(args);
    k.mName = base;
    for (int i = 0; i < order; ++i) k = k.derivative();
    return k;
}

std::string Kernel1D::spec() const {
    if (!mName.empty()) return mName;
    std::string s = "poly:" + std::to_string(mSupport) + "," + std::to_string(mDegree) + "," +
                    std::to_string(mDerivative) + ":";
    for (std::size_t i = 0; i < mCoef.size(); ++i) s += (i ? " " : "") + formatDouble(mCoef[i]);
    return s;
}

double Kernel1D::operator()(double x) const {
    const double half = 0.5 * mSupport;
    if (!(x >= -half && x < half)) return 0.0;
    int p = static_cast<int>(std::floor(x + half));
    if (p >= mSupport) p = mSupport - 1;
    const double u = x + half - p;
    const double* c = &mCoef[static_cast<std::size_t>(p) * (mDegree + 1)];
    double v = 0.0;
    for (int i = mDegree; i >= 0; --i) v = v * u + c[i];
    return v;
}

void Kernel1D::weights(double t, double* w) const {
    // w_j(t) = k(t - j) for j = -S/2+1 .. S/2 lies on piece p = S/2 - j at local u = t.
    const int n = mDegree + 1;
    for (int idx = 0; idx < mSupport; ++idx) {
        const int p = mSupport - 1 - idx;  // idx = j + S/2 - 1
        const double* c = &mCoef[static_cast<std::size_t>(p) * n];
        double v = 0.0;
        for (int i = mDegree; i >= 0; --i) v = v * t + c[i];
        w[idx] = v;
    }
}

void Kernel1D::weightsPadded(int supportWide, double t, double* w) const {
    const int pad = (supportWide - mSupport) / 2;
    for (int i = 0; i < pad; ++i) w[i] = w[supportWide - 1 - i] = 0.0;
    weights(t, w + pad);
}

Kernel1D Kernel1D::derivative() const {
    const int degree = std::max(0, mDegree - 1);
    std::vector<double> coef(static_cast<std::size_t>(mSupport) * (degree + 1), 0.0);
    for (int p = 0; p < mSupport; ++p) {
        for (int i = 1; i <= mDegree; ++i) {
            coef[p * (degree + 1) + (i - 1)] = i * mCoef[p * (mDegree + 1) + i];
        }
    }
    std::string name;
    if (!mName.empty()) {
        auto [base, order] = splitDerivative(mName);
        name = base + ":d" + std::to_string(order + 1);
    }
    return Kernel1D(mSupport, degree, std::move(coef), mDerivative + 1, std::move(name));
}

bool Kernel1D::operator==(const Kernel1D& o) const {
    return mSupport == o.mSupport && mDegree == o.mDegree && mDerivative == o.mDerivative &&
           mCoef == o.mCoef;
}

// ---- filter sets ----

namespace {
const std::map<std::string, std::string>& namedSets() {
    static const std::map<std::string, std::string> table = {
        {"bspline3", "bspline3/bspline3:d1/bspline3:d2"},
        {"catmull-rom", "ctmr/ctmr:d1/ctmr:d2"},
        {"ctmr-bspline3", "ctmr/bspline3:d1/bspline3:d2"},
    };
    return table;
}
}  // namespace

FilterSet FilterSet::fromSpec(std::string_view spec) {
    const auto& named = namedSets();
    auto it = named.find(std::string(spec));
    const std::string triple = it != named.end() ? it->second : std::string(spec);
    const std::size_t a = triple.find('/');
    const std::size_t b = a == std::string::npos ? a : triple.find('/', a + 1);
    if (a == std::string::npos || b == std::string::npos ||
        triple.find('/', b + 1) != std::string::npos) {
        std::string known;
        for (const auto& kv : named) known += (known.empty() ? "" : ", ") + kv.first;
        throw ConfigError(detail::concat("filter set '", spec, "': expected a name (", known,
                                         ") or three kernel specs 'value/d1/d2'"));
    }
    FilterSet fs{Kernel1D::fromSpec(triple.substr(0, a)),
                 Kernel1D::fromSpec(triple.substr(a + 1, b - a - 1)),
                 Kernel1D::fromSpec(triple.substr(b + 1))};
    CF_CHECK(ConfigError, fs.value.derivativeOrder() == 0 && fs.d1.derivativeOrder() == 1 &&
                              fs.d2.derivativeOrder() == 2,
             "filter set '", spec, "': derivative orders must be 0/1/2, got ",
             fs.value.derivativeOrder(), "/", fs.d1.derivativeOrder(), "/",
             fs.d2.derivativeOrder());
    return fs;
}

std::string FilterSet::spec() const { return value.spec() + "/" + d1.spec() + "/" + d2.spec(); }

int FilterSet::support() const {
    return std::max(value.support(), std::max(d1.support(), d2.support()));
}

std::vector<std::string> namedFilterSets() {
    std::vector<std::string> out;
    for (const auto& kv : namedSets()) out.push_back(kv.first);
    return out;
}

std::vector<std::string> registeredKernelSpecs() {
    std::vector<std::string> out;
    for (const auto& kv : baseKernels()) {
        if (kv.first == "bc" || kv.first == "tmf") continue;  // parameterised: listed below
        out.push_back(kv.first);
        out.push_back(kv.first + ":d1");
        out.push_back(kv.first + ":d2");
    }
    return out;
}

}  // namespace curvflow::curvature
