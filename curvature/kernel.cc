// SPDX-License-Identifier: Apache-2.0
#include "curvature/kernel.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <map>
#include <sstream>

#include "curvature/filter_design.h"
#include "curvature/kernel_properties.h"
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

std::string trim(std::string s) {
    while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.pop_back();
    std::size_t i = 0;
    while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
    return s.substr(i);
}

std::vector<std::string> splitList(const std::string& s, char sep) {
    std::vector<std::string> out;
    std::string cur;
    for (char c : s) {
        if (c == sep) {
            out.push_back(trim(cur));
            cur.clear();
        } else {
            cur += c;
        }
    }
    out.push_back(trim(cur));
    return out;
}

}  // namespace

/// A number as written in a spec: a decimal ("0.5", "-1e-3") or a fraction ("1/3", "-7/240").
double parseSpecNumber(const std::string& text, const std::string& context) {
    const std::string s = trim(text);
    auto parseOne = [&](const std::string& t) {
        char* end = nullptr;
        const double v = std::strtod(t.c_str(), &end);
        CF_CHECK(ConfigError, !t.empty() && end && *end == '\0' && std::isfinite(v), context,
                 ": '", text, "' is not a number (write decimals like 0.5 or fractions like 1/3)");
        return v;
    };
    const std::size_t slash = s.find('/');
    if (slash == std::string::npos) return parseOne(s);
    const double num = parseOne(s.substr(0, slash));
    const double den = parseOne(s.substr(slash + 1));
    CF_CHECK(ConfigError, den != 0.0, context, ": '", text, "' divides by zero");
    return num / den;
}

/// The shortest text that parseSpecNumber() turns back into exactly `v`: an integer, a
/// fraction p/q with q <= 10000 when one is exact in double arithmetic, else 17 digits.
std::string formatSpecNumber(double v) {
    char buf[48];
    for (long q = 1; q <= 10000; ++q) {
        const double pd = std::round(v * q);
        if (std::fabs(pd) > 1e15) break;
        if (pd / static_cast<double>(q) == v) {
            if (q == 1) {
                std::snprintf(buf, sizeof buf, "%.0f", pd);
            } else {
                std::snprintf(buf, sizeof buf, "%.0f/%ld", pd, q);
            }
            return buf;
        }
    }
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
}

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
        std::vector<double> piece = absPieces[a >= 0 ? a : -a - 1];
        piece.resize(degree + 1, 0.0);
        // x = a + u: |x| = a + u on the right half, -(a + u) = -a - u on the left half
        const std::vector<double> q = a >= 0 ? composeLinear(piece, a, 1.0)
                                             : composeLinear(piece, -a, -1.0);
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

// Möller's tmf family (see curvature/kernel_tmf_table.inc).
struct TmfEntry {
    const char* key;   // "D,C,A"
    int support;
    int degree;
    const char* coef;  // S*(N+1) rationals
    const char* coefA; // coefficients of the free parameter a, or nullptr
};

const TmfEntry kTmfTable[] = {
#include "curvature/kernel_tmf_table.inc"
};

std::vector<double> parseRationalList(const char* text, std::size_t expect, const char* key) {
    std::vector<double> out;
    std::istringstream in(text);
    std::string tok;
    while (in >> tok) out.push_back(parseSpecNumber(tok, "tmf table"));
    CF_CHECK(ConfigError, out.size() == expect, "tmf table entry ", key, " holds ", out.size(),
             " coefficients, expected ", expect);
    return out;
}

/// "n" or -1 -> -1; digits -> value.
int parseTmfIndex(const std::string& s, const std::string& spec, const char* what, int lo,
                  int hi) {
    if (s == "n" || s == "-1") return -1;
    char* end = nullptr;
    const long v = std::strtol(s.c_str(), &end, 10);
    CF_CHECK(ConfigError, !s.empty() && *end == '\0' && v >= lo && v <= hi, "kernel '", spec,
             "': ", what, " must be ", (lo < 0 ? "n or " : ""), std::max(lo, 0), "..", hi,
             ", got '", s, "'");
    return static_cast<int>(v);
}

Kernel1D makeTmf(const std::string& args) {
    const std::string spec = "tmf:" + args;
    const std::vector<std::string> f = splitList(args, ',');
    CF_CHECK(ConfigError, f.size() == 3 || f.size() == 4, "kernel '", spec,
             "': expected tmf:D,C,A or tmf:D,C,A,a with D in {n,0,1,2} (n: value filter that "
             "need not interpolate, 0: interpolating), C in {n,0,1,2,3}, A in {1,2,3,4}");
    const int d = parseTmfIndex(f[0], spec, "derivative D", -1, 2);
    const int c = parseTmfIndex(f[1], spec, "continuity C", -1, 3);
    const int a = parseTmfIndex(f[2], spec, "accuracy A", 1, 4);
    const double param = f.size() == 4 ? parseSpecNumber(f[3], spec) : 0.0;
    auto idx = [](int v) { return v < 0 ? std::string("n") : std::to_string(v); };
    const std::string key = idx(d) + "," + idx(c) + "," + std::to_string(a);
    for (const TmfEntry& e : kTmfTable) {
        if (key != e.key) continue;
        const std::size_t n = static_cast<std::size_t>(e.support) * (e.degree + 1);
        std::vector<double> coef = parseRationalList(e.coef, n, e.key);
        std::string name = "tmf:" + key;
        if (e.coefA) {
            const std::vector<double> ca = parseRationalList(e.coefA, n, e.key);
            for (std::size_t i = 0; i < n; ++i) coef[i] += param * ca[i];
            if (param != 0.0) name += "," + formatSpecNumber(param);
        }
        return Kernel1D(e.support, e.degree, std::move(coef), std::max(d, 0), std::move(name));
    }
    throw ConfigError(detail::concat("kernel '", spec, "': no tmf entry ", key));
}

Kernel1D makeBC(const std::string& args) {
    const std::vector<std::string> f = splitList(args, ',');
    CF_CHECK(ConfigError, f.size() == 2, "kernel 'bc:", args,
             "': expected bc:B,C (Mitchell-Netravali; e.g. bc:1/3,1/3, bc:0,1/2 = Catmull-Rom, "
             "bc:1,0 = cubic B-spline)");
    const double B = parseSpecNumber(f[0], "bc:" + args);
    const double C = parseSpecNumber(f[1], "bc:" + args);
    // Mitchell & Netravali 1988, in |x|:
    //  |x| < 1:      ((12-9B-6C)|x|^3 + (-18+12B+6C)|x|^2 + (6-2B)) / 6
    //  1 <= |x| < 2: ((-B-6C)|x|^3 + (6B+30C)|x|^2 + (-12B-48C)|x| + (8B+24C)) / 6
    return evenKernelFromAbsPieces(
        4,
        {{(6 - 2 * B) / 6, 0.0, (-18 + 12 * B + 6 * C) / 6, (12 - 9 * B - 6 * C) / 6},
         {(8 * B + 24 * C) / 6, (-12 * B - 48 * C) / 6, (6 * B + 30 * C) / 6, (-B - 6 * C) / 6}},
        0, "bc:" + formatSpecNumber(B) + "," + formatSpecNumber(C));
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
        {"bspline5",
         [](const std::string& args) {
             requireNoArgs("bspline5", args);
             // quintic B-spline (B_5 = box convolved 6 times), in |x|:
             //  [0,1): 11/20 - x^2/2 + x^4/4 - |x|^5/12
             //  [1,2): 17/40 + 5|x|/8 - 7x^2/4 + 5|x|^3/4 - 3x^4/8 + |x|^5/24
             //  [2,3): (3 - |x|)^5 / 120
             return evenKernelFromAbsPieces(
                 6,
                 {{11.0 / 20, 0.0, -0.5, 0.0, 0.25, -1.0 / 12},
                  {17.0 / 40, 5.0 / 8, -7.0 / 4, 5.0 / 4, -3.0 / 8, 1.0 / 24},
                  {81.0 / 40, -27.0 / 8, 9.0 / 4, -3.0 / 4, 1.0 / 8, -1.0 / 120}},
                 0, "bspline5");
         }},
        {"ctmr",
         [](const std::string& args) {
             requireNoArgs("ctmr", args);
             // Catmull-Rom: |x|<1: 1 - 5/2 x^2 + 3/2 |x|^3;  1<=|x|<2: 2 - 4|x| + 5/2 x^2 - 1/2 |x|^3
             return evenKernelFromAbsPieces(4, {{1.0, 0.0, -2.5, 1.5}, {2.0, -4.0, 2.5, -0.5}},
                                            0, "ctmr");
         }},
        {"c4hexic",
         [](const std::string& args) {
             requireNoArgs("c4hexic", args);
             // The 6-sample, C4, hexic (degree 6) value filter that reproduces cubics (4-EF) and
             // nearly interpolates (k(0) = 69/80); numerically Teem's nrrdKernelC4Hexic. In |x|:
             //  [0,1): 69/80 - 23/16 x^2 + 19/16 x^4 - 7/12 |x|^5 + 1/16 x^6
             //  [1,2): 3/160 + 35/8 |x| - 341/32 x^2 + 10 |x|^3 - 147/32 x^4 + 25/24 |x|^5 - 3/32 x^6
             //  [2,3): 1539/160 - 189/8 |x| + 747/32 x^2 - 12 |x|^3 + 109/32 x^4 - 61/120 |x|^5 + 1/32 x^6
             return evenKernelFromAbsPieces(
                 6,
                 {{69.0 / 80, 0.0, -23.0 / 16, 0.0, 19.0 / 16, -7.0 / 12, 1.0 / 16},
                  {3.0 / 160, 35.0 / 8, -341.0 / 32, 10.0, -147.0 / 32, 25.0 / 24, -3.0 / 32},
                  {1539.0 / 160, -189.0 / 8, 747.0 / 32, -12.0, 109.0 / 32, -61.0 / 120, 1.0 / 32}},
                 0, "c4hexic");
         }},
        {"bc", makeBC},
        {"tmf", makeTmf},
        {"design",
         [](const std::string& args) {
             return designFilterOrThrow(FilterDesignSpec::parseArgs(args));
         }},
    };
    return table;
}

/// Teem's names (nrrdKernelParse) for the same kernels, so specs written for teem-gprobe work.
const std::map<std::string, std::string>& kernelAliases() {
    static const std::map<std::string, std::string> table = {
        {"bspln3", "bspline3"},     {"bspln3d", "bspline3:d1"},   {"bspln3dd", "bspline3:d2"},
        {"bspln5", "bspline5"},     {"bspln5d", "bspline5:d1"},   {"bspln5dd", "bspline5:d2"},
        {"ctmrd", "ctmr:d1"},       {"ctmrdd", "ctmr:d2"},        {"catmull-rom", "ctmr"},
        {"c4hexicd", "c4hexic:d1"}, {"c4hexicdd", "c4hexic:d2"},  {"c4h", "c4hexic"},
        {"c4hd", "c4hexic:d1"},     {"c4hdd", "c4hexic:d2"},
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
    std::string tok;
    while (in >> tok) coef.push_back(parseSpecNumber(tok, "raw kernel spec"));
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
    CF_CHECK(ConfigError, derivativeOrder >= 0, "kernel derivative order must be >= 0, got ",
             derivativeOrder);
    CF_CHECK(ConfigError, mCoef.size() == static_cast<std::size_t>(support) * (degree + 1),
             "kernel table has ", mCoef.size(), " coefficients, expected support*(degree+1) = ",
             support * (degree + 1));
    for (double v : mCoef) {
        CF_CHECK(ConfigError, std::isfinite(v), "kernel table holds a non-finite coefficient");
    }
}

Kernel1D Kernel1D::fromSpec(std::string_view specIn) {
    const std::string spec = trim(std::string(specIn));
    if (spec.substr(0, 5) == "poly:") return parseRawTable(spec);
    auto [base, order] = splitDerivative(spec);
    for (auto more = splitDerivative(base); more.second > 0; more = splitDerivative(base)) {
        base = more.first;  // "bspline3:d1:d1" is "bspline3:d2"
        order += more.second;
    }
    const auto& aliases = kernelAliases();
    if (auto al = aliases.find(base); al != aliases.end()) {
        auto [aliasBase, aliasOrder] = splitDerivative(al->second);
        base = aliasBase;
        order += aliasOrder;
    }
    const std::size_t colon = base.find(':');
    const std::string name = base.substr(0, colon);
    const std::string args = colon == std::string::npos ? std::string() : base.substr(colon + 1);
    const auto& table = baseKernels();
    auto it = table.find(name);
    if (it == table.end()) {
        std::string known;
        for (const auto& kv : table) known += (known.empty() ? "" : ", ") + kv.first;
        throw ConfigError(detail::concat(
            "unknown kernel '", spec, "'; known kernels: ", known,
            " (bc:B,C  tmf:D,C,A[,a]  design:D,C,A,S,N; append :d1 or :d2 for derivatives; "
            "Teem names bspln3, ctmrd, c4hexicdd ... are accepted; raw tables as "
            "poly:S,deg,d:coefs)"));
    }
    Kernel1D k = it->second(args);
    if (k.mName.empty()) k.mName = base;
    for (int i = 0; i < order; ++i) {
        // The table's derivative drops the delta functions at the knots where the kernel
        // jumps, so it is the kernel's derivative only where the kernel is continuous.
        const int m = continuityOrder(k);
        CF_CHECK(ConfigError, m >= 0, "kernel '", spec, "': '", k.spec(),
                 "' is discontinuous, so differentiating its table does not give its "
                 "derivative; use a C0 (or smoother) kernel, e.g. tmf:D,0,A");
        k = k.derivative();
    }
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
        {"bspline5", "bspline5/bspline5:d1/bspline5:d2"},
        {"catmull-rom", "ctmr/ctmr:d1/ctmr:d2"},
        {"ctmr-bspline3", "ctmr/bspline3:d1/bspline3:d2"},  // paper Fig. 3(d)
        {"c4hexic", "c4hexic/c4hexic:d1/c4hexic:d2"},
        {"moller8", "tmf:0,3,4/tmf:1,3,4/tmf:2,3,4"},       // paper Fig. 3(b)
        // paper Fig. 3(c), the best 4-sample set of the paper's search: value 0-D C3 3-EF
        // (degree 7), first derivative 1-D C2 2-EF (degree 4); the OCR lost the second
        // derivative's line, and the only 4-sample 2-EF second-derivative filter is
        // tmf:2,0,2 (= bspline3:d2; unique at every degree, none is C1)
        {"moller4", "tmf:0,3,3/tmf:1,2,2/tmf:2,0,2"},
    };
    return table;
}
}  // namespace

FilterSet FilterSet::fromSpec(std::string_view spec) {
    const auto& named = namedSets();
    auto it = named.find(trim(std::string(spec)));
    const std::string triple = it != named.end() ? it->second : std::string(spec);
    // Kernel specs are separated by '/', but fractions ("bc:1/3,1/3") hold '/' too: a
    // separator is a '/' followed by the start of a kernel name (a letter).
    auto nextSep = [&](std::size_t from) {
        for (std::size_t i = from; i + 1 < triple.size(); ++i) {
            if (triple[i] == '/' && std::isalpha(static_cast<unsigned char>(triple[i + 1]))) return i;
        }
        return std::string::npos;
    };
    const std::size_t a = nextSep(0);
    const std::size_t b = a == std::string::npos ? a : nextSep(a + 1);
    if (a == std::string::npos || b == std::string::npos || nextSep(b + 1) != std::string::npos) {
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

std::string teemKernelSpec(const Kernel1D& k) {
    auto [base, order] = splitDerivative(k.spec());
    const std::size_t colon = base.find(':');
    const std::string name = base.substr(0, colon);
    const std::string args = colon == std::string::npos ? std::string() : base.substr(colon + 1);
    const std::string ds = order == 0 ? "" : order == 1 ? "d" : order == 2 ? "dd" : "ddd";
    if (order > 3) return "";
    if (name == "tent") return order == 0 ? "tent" : "";
    if (name == "bspline3") return "bspln3" + ds;
    if (name == "bspline5") return "bspln5" + ds;
    if (name == "ctmr") return order <= 2 ? "ctmr" + ds : "";
    if (name == "c4hexic") return order <= 2 ? "c4hexic" + ds : "";
    if (name == "bc" && order <= 2) {
        const std::vector<std::string> f = splitList(args, ',');
        return "cubic" + ds + ":" + formatDouble(parseSpecNumber(f[0], "bc")) + "," +
               formatDouble(parseSpecNumber(f[1], "bc"));
    }
    if (name == "tmf" && order == 0) {
        std::vector<std::string> f = splitList(args, ',');
        std::string out = "tmf:" + f[0] + "," + f[1] + "," + f[2];
        if (f.size() == 4) out += "," + formatDouble(parseSpecNumber(f[3], "tmf"));
        return out;
    }
    return "";
}

std::vector<std::string> registeredKernelSpecs() {
    std::vector<std::string> bases = {
        "tent", "bspline3", "bspline5", "ctmr", "c4hexic",
        // Mitchell-Netravali: cubic B-spline, Catmull-Rom, Mitchell's (1/3,1/3), and two more
        "bc:1,0", "bc:0,1/2", "bc:1/3,1/3", "bc:0,0", "bc:1/2,1/4",
        // solver-designed filters (curvature/filter_design.h)
        "design:0,1,3,4,3", "design:n,2,2,4,3", "design:1,1,2,4,3", "design:2,1,2,6,3",
        "design:0,3,4,6,6", "design:1,3,4,6,6", "design:2,3,4,8,5", "design:0,1,2,4,3",
    };
    auto idx = [](int v) { return v < 0 ? std::string("n") : std::to_string(v); };
    for (int d = -1; d <= 2; ++d) {
        for (int c = -1; c <= 3; ++c) {
            for (int a = 1; a <= 4; ++a) bases.push_back("tmf:" + idx(d) + "," + idx(c) + "," + std::to_string(a));
        }
    }
    // members with a free parameter, at a non-default value
    bases.push_back("tmf:1,0,3,1/12");
    bases.push_back("tmf:2,1,4,-38");
    bases.push_back("tmf:n,1,4,1/36");
    std::vector<std::string> out;
    for (const std::string& b : bases) {
        out.push_back(b);
        Kernel1D k = Kernel1D::fromSpec(b);
        const int m = continuityOrder(k);
        if (m >= 0) out.push_back(b + ":d1");
        if (m >= 1) out.push_back(b + ":d2");
    }
    return out;
}

}  // namespace curvflow::curvature
