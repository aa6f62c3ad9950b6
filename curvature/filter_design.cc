// SPDX-License-Identifier: Apache-2.0
#include "curvature/util/math.h"
#include "curvature/filter_design.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <vector>

#include <Eigen/Dense>

#include "curvature/kernel_properties.h"
#include "curvature/util/error.h"

namespace curvflow::curvature {

namespace {

using Matrix = Eigen::MatrixXd;
using Vector = Eigen::VectorXd;

/// The linear system A c = b of a design request; rows scaled to unit largest entry.
struct System {
    std::vector<std::vector<double>> rows;
    std::vector<double> rhs;
    std::vector<const char*> what;  // which constraint family each row belongs to
    int unknowns = 0;

    void add(std::vector<double> row, double b, const char* kind) {
        double m = 0.0;
        for (double v : row) m = std::max(m, std::fabs(v));
        if (m == 0.0) {
            // 0 = b: keep it (inconsistent when b != 0), unscaled
            rows.push_back(std::move(row));
            rhs.push_back(b);
        } else {
            for (double& v : row) v /= m;
            rows.push_back(std::move(row));
            rhs.push_back(b / m);
        }
        what.push_back(kind);
    }
};

System buildSystem(const FilterDesignSpec& s) {
    const int S = s.support, N = s.degree, n1 = N + 1;
    System sys;
    sys.unknowns = S * n1;
    auto at = [&](int p, int i) { return p * n1 + i; };

    // symmetry: P_{S-1-p}(1-u) = (-1)^d P_p(u); coefficient of u^j of b(1-u) is
    // sum_i b_i C(i,j) (-1)^j. Pieces p < S/2 suffice (the others are the same equations).
    const double sign = (s.derivative % 2) ? -1.0 : 1.0;
    for (int p = 0; p < S / 2; ++p) {
        for (int j = 0; j <= N; ++j) {
            std::vector<double> row(sys.unknowns, 0.0);
            for (int i = j; i <= N; ++i) row[at(S - 1 - p, i)] += binomial(i, j) * ((j % 2) ? -1.0 : 1.0);
            row[at(p, j)] -= sign;
            sys.add(std::move(row), 0.0, "symmetry");
        }
    }
    // continuity C^M at the S+1 knots (the ends meet zero)
    for (int m = 0; m <= s.continuity; ++m) {
        for (int knot = 0; knot <= S; ++knot) {
            std::vector<double> row(sys.unknowns, 0.0);
            if (knot > 0) {  // piece knot-1 at u = 1
                for (int i = m; i <= N; ++i) row[at(knot - 1, i)] += factorial(i) / factorial(i - m);
            }
            if (knot < S && m <= N) row[at(knot, m)] -= factorial(m);  // piece knot at u = 0
            sys.add(std::move(row), 0.0, "continuity");
        }
    }
    // accuracy (Eq. 4): a_n(u) = ((-1)^n/n!) sum_p (u + c_p)^n P_p(u) == delta_{n,d}
    for (int n = 0; n < s.derivative + s.accuracy; ++n) {
        const double scale = ((n % 2) ? -1.0 : 1.0) / factorial(n);
        for (int j = 0; j <= N + n; ++j) {
            std::vector<double> row(sys.unknowns, 0.0);
            for (int p = 0; p < S; ++p) {
                const double cp = -0.5 * S + p;
                for (int i = std::max(0, j - n); i <= std::min(N, j); ++i) {
                    const int l = j - i;  // power of u taken from (u + c_p)^n
                    row[at(p, i)] += scale * binomial(n, l) * std::pow(cp, n - l);
                }
            }
            sys.add(std::move(row), (n == s.derivative && j == 0) ? 1.0 : 0.0, "accuracy");
        }
    }
    // interpolation: k(j) = delta_j, i.e. P_p(0) = [p == S/2]
    if (s.interpolating) {
        for (int p = 0; p < S; ++p) {
            std::vector<double> row(sys.unknowns, 0.0);
            row[at(p, 0)] = 1.0;
            sys.add(std::move(row), p == S / 2 ? 1.0 : 0.0, "interpolation");
        }
    }
    return sys;
}

std::string validate(const FilterDesignSpec& s) {
    std::ostringstream os;
    if (s.support < 2 || s.support % 2 || s.support > 16) {
        os << "support S must be even and in 2..16, got " << s.support;
    } else if (s.degree < -1 || s.degree > 15) {
        os << "degree N must be in 0..15 (or -1: the lowest that admits a solution), got "
           << s.degree;
    } else if (s.derivative < 0 || s.derivative > 6) {
        os << "derivative d must be in 0..6, got " << s.derivative;
    } else if (s.accuracy < 1 || s.accuracy > 12) {
        os << "accuracy k (k-EF) must be in 1..12, got " << s.accuracy;
    } else if (s.continuity < -1 || s.continuity > 12) {
        os << "continuity M (C^M) must be n (-1) or 0..12, got " << s.continuity;
    } else if (s.interpolating && s.derivative != 0) {
        os << "only value filters (d = 0) can be interpolating";
    }
    return os.str();
}

struct Solved {
    bool consistent = false;
    int rank = 0;
    Vector c;
    double residual = 0.0;
};

double noiseGainOf(const Vector& c, int S, int N) {
    double g = 0.0;
    for (int p = 0; p < S; ++p) {
        for (int i = 0; i <= N; ++i) {
            for (int j = 0; j <= N; ++j) g += c[p * (N + 1) + i] * c[p * (N + 1) + j] / (i + j + 1);
        }
    }
    return g;
}

/// Monomial coefficients (rows: power k) of the orthonormal shifted Legendre polynomials
/// phi_i(u) = sqrt(2i+1) P_i(2u - 1) on [0, 1] (columns: i): int_0^1 phi_i phi_j = delta_ij.
Matrix orthonormalBasis(int degree) {
    const int n1 = degree + 1;
    Matrix M = Matrix::Zero(n1, n1);
    for (int i = 0; i < n1; ++i) {
        for (int k = 0; k <= i; ++k) {
            M(k, i) = std::sqrt(2.0 * i + 1) * (((i + k) % 2) ? -1.0 : 1.0) * binomial(i, k) *
                      binomial(i + k, k);
        }
    }
    return M;
}

/// Legendre coefficients of a table given by monomial coefficients, piece by piece:
/// ||legendreCoefficients(c)||^2 = int k(x)^2 dx.
Matrix legendreCoefficients(const Matrix& monomial, int support, int degree) {
    const int n1 = degree + 1;
    const Matrix M = orthonormalBasis(degree);  // upper triangular: c = M y
    Matrix out(monomial.rows(), monomial.cols());
    for (int p = 0; p < support; ++p) {
        out.middleRows(p * n1, n1) =
            M.triangularView<Eigen::Upper>().solve(monomial.middleRows(p * n1, n1));
    }
    return out;
}

Solved solveSystem(const System& sys, const FilterDesignSpec& s) {
    const int m = static_cast<int>(sys.rows.size()), n = sys.unknowns;
    Matrix A(m, n);
    Vector b(m);
    for (int r = 0; r < m; ++r) {
        for (int c = 0; c < n; ++c) A(r, c) = sys.rows[r][c];
        b[r] = sys.rhs[r];
    }
    Solved out;
    Eigen::JacobiSVD<Matrix> svd(A, Eigen::ComputeFullU | Eigen::ComputeFullV);
    const Vector& sv = svd.singularValues();
    const double smax = sv.size() ? sv[0] : 0.0;
    const double tol = std::max(m, n) * 1e-13 * std::max(smax, 1.0);
    int rank = 0;
    for (int i = 0; i < sv.size(); ++i) rank += sv[i] > tol ? 1 : 0;
    out.rank = rank;
    // least-squares, least-norm particular solution x0 = V S^+ U^T b (choice "norm")
    Vector x0 = Vector::Zero(n);
    const Vector utb = svd.matrixU().transpose() * b;
    for (int i = 0; i < rank; ++i) x0 += svd.matrixV().col(i) * (utb[i] / sv[i]);
    Vector x = x0;
    if (rank < n && s.choice == FilterDesignSpec::Choice::MinimumNoiseGain) {
        // least int k^2 over x0 + Z z (Z: null space of A). In the orthonormal Legendre
        // coordinates W of each piece int k^2 = ||W (x0 + Z z)||^2: a least-squares problem
        // in z, solved by QR (no normal equations, so no squared Hilbert conditioning).
        const Matrix Z = svd.matrixV().rightCols(n - rank);
        const Matrix WZ = legendreCoefficients(Z, s.support, s.degree);
        const Vector Wx0 = legendreCoefficients(x0, s.support, s.degree);
        const Vector z = WZ.colPivHouseholderQr().solve(-Wx0);
        x = x0 + Z * z;
    }
    out.c = x;
    out.residual = (A * x - b).cwiseAbs().maxCoeff();
    out.consistent = out.residual <= 1e-10;
    return out;
}

/// Zero out coefficients that are round-off (so that, e.g., a unique solution reproduces the
/// classic table's exact zeros).
void cleanTable(Vector& c) {
    const double m = c.cwiseAbs().maxCoeff();
    for (int i = 0; i < c.size(); ++i) {
        if (std::fabs(c[i]) <= 1e-14 * m) c[i] = 0.0;
    }
}

std::string describeRequest(const FilterDesignSpec& s) {
    std::ostringstream os;
    os << s.derivative << "-D";
    if (s.interpolating) os << " interpolating";
    os << ", " << (s.continuity < 0 ? std::string("no continuity") : "C" + std::to_string(s.continuity))
       << ", " << s.accuracy << "-EF, S=" << s.support << ", degree " << s.degree;
    return os.str();
}

bool feasible(const FilterDesignSpec& s) {
    if (!validate(s).empty()) return false;
    return solveSystem(buildSystem(s), s).consistent;
}

}  // namespace

std::string FilterDesignSpec::spec() const {
    std::string d = derivative == 0 && !interpolating ? "n" : std::to_string(derivative);
    std::string c = continuity < 0 ? "n" : std::to_string(continuity);
    std::string out = "design:" + d + "," + c + "," + std::to_string(accuracy) + "," +
                      std::to_string(support);
    if (degree >= 0) out += "," + std::to_string(degree);
    if (choice == Choice::MinimumCoefficientNorm) out += ",norm";
    return out;
}

FilterDesignSpec FilterDesignSpec::parseArgs(std::string_view argsIn) {
    const std::string args(argsIn);
    std::vector<std::string> f;
    {
        std::string cur;
        for (char ch : args) {
            if (ch == ',') {
                f.push_back(cur);
                cur.clear();
            } else if (ch != ' ') {
                cur += ch;
            }
        }
        f.push_back(cur);
    }
    const std::string usage =
        "expected design:D,C,A,S[,N][,noise|norm]: D derivative (n = value filter, 0 = "
        "interpolating value filter, 1, 2, ...), C continuity (n or 0, 1, ...), A accuracy "
        "(A-EF), S support (even), N polynomial degree (omitted: the lowest that admits a "
        "solution); e.g. design:0,1,3,4,3 = Catmull-Rom";
    std::string choiceText;
    if (!f.empty() && (f.back() == "noise" || f.back() == "norm")) {
        choiceText = f.back();
        f.pop_back();
    } else if (f.size() == 6) {
        choiceText = f.back();
        f.pop_back();
    }
    CF_CHECK(ConfigError, f.size() == 4 || f.size() == 5, "kernel 'design:", args, "': ", usage);
    auto num = [&](const std::string& t, bool allowN) {
        if (allowN && (t == "n" || t == "-1")) return -1;
        char* end = nullptr;
        const long v = std::strtol(t.c_str(), &end, 10);
        CF_CHECK(ConfigError, !t.empty() && *end == '\0', "kernel 'design:", args, "': '", t,
                 "' is not an integer; ", usage);
        return static_cast<int>(v);
    };
    FilterDesignSpec s;
    const int d = num(f[0], true);
    s.derivative = std::max(d, 0);
    s.interpolating = d == 0;
    s.continuity = num(f[1], true);
    s.accuracy = num(f[2], false);
    s.support = num(f[3], false);
    s.degree = f.size() == 5 ? num(f[4], false) : -1;
    CF_CHECK(ConfigError, f.size() == 4 || s.degree >= 0, "kernel 'design:", args,
             "': degree must be >= 0 (omit it for the lowest that admits a solution)");
    if (!choiceText.empty()) {
        CF_CHECK(ConfigError, choiceText == "noise" || choiceText == "norm", "kernel 'design:", args,
                 "': the choice must be 'noise' (least white-noise gain, the default) or 'norm' "
                 "(least coefficient norm), got '", choiceText, "'");
        s.choice = choiceText == "norm" ? Choice::MinimumCoefficientNorm : Choice::MinimumNoiseGain;
    }
    const std::string bad = validate(s);
    CF_CHECK(ConfigError, bad.empty(), "kernel 'design:", args, "': ", bad);
    return s;
}

FilterDesignResult designFilter(const FilterDesignSpec& s) {
    FilterDesignResult r;
    r.reason = validate(s);
    if (!r.reason.empty()) {
        r.status = FilterDesignStatus::Invalid;
        return r;
    }
    if (s.degree < 0) {
        // the lowest degree that admits a solution
        for (int deg = 0; deg <= 15; ++deg) {
            FilterDesignSpec t = s;
            t.degree = deg;
            FilterDesignResult rt = designFilter(t);
            if (rt.ok()) {
                rt.kernel = Kernel1D(rt.kernel.support(), rt.kernel.degree(),
                                     rt.kernel.coefficients(), rt.kernel.derivativeOrder(), s.spec());
                return rt;
            }
        }
        r.status = FilterDesignStatus::NoSolution;
        FilterDesignSpec t = s;
        t.degree = 15;
        r.reason = "no " + describeRequest(t).substr(0, describeRequest(t).rfind(", degree")) +
                   " filter exists for any degree up to 15";
        if (s.support < s.derivative + s.accuracy) {
            r.reason += "; a " + std::to_string(s.derivative) + "-D " + std::to_string(s.accuracy) +
                        "-EF filter needs support S >= d + k = " +
                        std::to_string(s.derivative + s.accuracy);
        }
        return r;
    }
    const System sys = buildSystem(s);
    r.unknowns = sys.unknowns;
    r.equations = static_cast<int>(sys.rows.size());
    const Solved sol = solveSystem(sys, s);
    r.rank = sol.rank;
    r.freeParameters = r.unknowns - r.rank;
    r.residual = sol.residual;
    if (!sol.consistent) {
        r.status = FilterDesignStatus::NoSolution;
        std::ostringstream os;
        os << "no " << describeRequest(s) << " filter exists (the " << r.equations
           << " constraints on " << r.unknowns << " coefficients are inconsistent; least-squares"
           << " residual " << sol.residual << ")";
        if (s.support < s.derivative + s.accuracy) {
            os << "; a " << s.derivative << "-D " << s.accuracy << "-EF filter needs support S >= d + k = "
               << s.derivative + s.accuracy;
        }
        // nearest feasible requests, as hints
        std::vector<std::string> hints;
        FilterDesignSpec t = s;
        if (s.accuracy > 1) {
            t = s;
            t.accuracy = s.accuracy - 1;
            if (feasible(t)) hints.push_back("accuracy " + std::to_string(t.accuracy) + "-EF");
        }
        if (s.continuity >= 0) {
            t = s;
            t.continuity = s.continuity - 1;
            if (feasible(t)) hints.push_back(t.continuity < 0 ? std::string("no continuity")
                                                              : "C" + std::to_string(t.continuity));
        }
        for (int deg = s.degree + 1; deg <= std::min(15, s.degree + 4); ++deg) {
            t = s;
            t.degree = deg;
            if (feasible(t)) {
                hints.push_back("degree " + std::to_string(deg));
                break;
            }
        }
        for (int sup = s.support + 2; sup <= std::min(16, s.support + 4); sup += 2) {
            t = s;
            t.support = sup;
            if (feasible(t)) {
                hints.push_back("support " + std::to_string(sup));
                break;
            }
        }
        if (s.interpolating) {
            t = s;
            t.interpolating = false;
            if (feasible(t)) hints.push_back("a non-interpolating value filter (D = n)");
        }
        if (!hints.empty()) {
            os << "; feasible with ";
            for (std::size_t i = 0; i < hints.size(); ++i) os << (i ? " or " : "") << hints[i];
        }
        r.reason = os.str();
        return r;
    }
    Vector c = sol.c;
    cleanTable(c);
    std::vector<double> coef(c.data(), c.data() + c.size());
    r.kernel = Kernel1D(s.support, s.degree, std::move(coef), s.derivative, s.spec());
    r.residual = designResidual(s, r.kernel);
    r.noiseGain = noiseGainOf(c, s.support, s.degree);
    if (r.residual > 1e-10) {
        r.status = FilterDesignStatus::NoSolution;
        std::ostringstream os;
        os << describeRequest(s) << ": the solver's table misses its constraints by " << r.residual
           << " (ill-conditioned; try a lower degree)";
        r.reason = os.str();
        r.kernel = Kernel1D();
        return r;
    }
    r.status = FilterDesignStatus::Ok;
    return r;
}

Kernel1D designFilterOrThrow(const FilterDesignSpec& s) {
    FilterDesignResult r = designFilter(s);
    CF_CHECK(ConfigError, r.ok(), "kernel '", s.spec(), "': ", r.reason);
    return r.kernel;
}

double designResidual(const FilterDesignSpec& s, const Kernel1D& k) {
    if (s.degree < 0) {
        FilterDesignSpec t = s;
        t.degree = k.degree();
        return designResidual(t, k);
    }
    CF_CHECK(ConfigError, k.support() == s.support && k.degree() == s.degree,
             "designResidual: kernel '", k.spec(), "' has S=", k.support(), ", degree ",
             k.degree(), "; the request has S=", s.support, ", degree ", s.degree);
    const System sys = buildSystem(s);
    const std::vector<double>& c = k.coefficients();
    double worst = 0.0;
    for (std::size_t r = 0; r < sys.rows.size(); ++r) {
        double v = -sys.rhs[r];
        for (int j = 0; j < sys.unknowns; ++j) v += sys.rows[r][j] * c[j];
        worst = std::max(worst, std::fabs(v));
    }
    return worst;
}

}  // namespace curvflow::curvature
