// SPDX-License-Identifier: Apache-2.0
#include "curvature/util/math.h"
#include "curvature/kernel_properties.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace curvflow::curvature {

namespace {

const double* piece(const Kernel1D& k, int p) {
    return &k.coefficients()[static_cast<std::size_t>(p) * (k.degree() + 1)];
}

double maxAbsCoef(const Kernel1D& k) {
    double m = 0.0;
    for (double c : k.coefficients()) m = std::max(m, std::fabs(c));
    return m;
}

/// Coefficients of (u + c)^n in u.
std::vector<double> shiftedPower(double c, int n) {
    std::vector<double> out(n + 1);
    for (int j = 0; j <= n; ++j) out[j] = binomial(n, j) * std::pow(c, n - j);
    return out;
}

/// Value of the m-th derivative of piece p at u (0 or 1), and the sum of |terms|.
std::pair<double, double> pieceDerivativeAt(const Kernel1D& k, int p, int m, double u) {
    const double* c = piece(k, p);
    double v = 0.0, a = 0.0;
    for (int i = m; i <= k.degree(); ++i) {
        double f = 1.0;
        for (int j = 0; j < m; ++j) f *= (i - j);
        const double term = f * c[i] * std::pow(u, i - m);
        v += term;
        a += std::fabs(term);
    }
    return {v, a};
}

}  // namespace

double kernelMoment(const Kernel1D& k, int n) {
    const int S = k.support();
    double sum = 0.0;
    for (int p = 0; p < S; ++p) {
        const std::vector<double> xp = shiftedPower(-0.5 * S + p, n);
        const double* c = piece(k, p);
        for (int i = 0; i <= k.degree(); ++i) {
            for (int j = 0; j <= n; ++j) sum += c[i] * xp[j] / (i + j + 1);
        }
    }
    return sum;
}

std::vector<double> errorCoefficient(const Kernel1D& k, int n, std::vector<double>* absTerms) {
    // a_n(u) = ((-1)^n / n!) sum_p (u + c_p)^n P_p(u),  c_p = -S/2 + p   (Eq. 4)
    const int S = k.support();
    const int deg = k.degree();
    std::vector<double> out(deg + n + 1, 0.0), mag(deg + n + 1, 0.0);
    const double scale = ((n % 2) ? -1.0 : 1.0) / factorial(n);
    for (int p = 0; p < S; ++p) {
        const std::vector<double> xp = shiftedPower(-0.5 * S + p, n);
        const double* c = piece(k, p);
        for (int i = 0; i <= deg; ++i) {
            for (int j = 0; j <= n; ++j) {
                const double term = scale * c[i] * xp[j];
                out[i + j] += term;
                mag[i + j] += std::fabs(term);
            }
        }
    }
    if (absTerms) *absTerms = std::move(mag);
    return out;
}

namespace {
/// a_n(t) == target identically in t?
bool errorCoefficientIs(const Kernel1D& k, int n, double target, double tol) {
    std::vector<double> mag;
    const std::vector<double> a = errorCoefficient(k, n, &mag);
    const double floor = maxAbsCoef(k) / factorial(n);
    for (std::size_t j = 0; j < a.size(); ++j) {
        const double want = j == 0 ? target : 0.0;
        if (std::fabs(a[j] - want) > tol * (mag[j] + floor + std::fabs(want))) return false;
    }
    return true;
}
}  // namespace

int accuracyOrder(const Kernel1D& k, double tol, int maxOrder) {
    const int d = k.derivativeOrder();
    for (int n = 0; n <= d; ++n) {
        if (!errorCoefficientIs(k, n, n == d ? 1.0 : 0.0, tol)) return 0;
    }
    for (int n = d + 1; n < d + maxOrder; ++n) {
        if (!errorCoefficientIs(k, n, 0.0, tol)) return n - d;
    }
    return maxOrder;
}

int continuityOrder(const Kernel1D& k, double tol) {
    const int S = k.support();
    const double floor = maxAbsCoef(k);
    for (int m = 0; m <= k.degree(); ++m) {
        double fm = 1.0;
        for (int j = 2; j <= m; ++j) fm *= j;
        for (int knot = 0; knot <= S; ++knot) {
            // left side: piece knot-1 at u = 1 (zero before the first piece);
            // right side: piece knot at u = 0 (zero after the last piece)
            std::pair<double, double> L{0.0, 0.0}, R{0.0, 0.0};
            if (knot > 0) L = pieceDerivativeAt(k, knot - 1, m, 1.0);
            if (knot < S) R = pieceDerivativeAt(k, knot, m, 0.0);
            if (std::fabs(L.first - R.first) > tol * (L.second + R.second + fm * floor)) {
                return m - 1;
            }
        }
    }
    return k.degree();  // only the zero kernel gets here
}

bool isSymmetric(const Kernel1D& k, double tol) {
    // P_{S-1-p}(1 - u) == (-1)^d P_p(u)
    const int S = k.support();
    const int deg = k.degree();
    const double sign = (k.derivativeOrder() % 2) ? -1.0 : 1.0;
    const double floor = maxAbsCoef(k);
    for (int p = 0; p < S; ++p) {
        const double* a = piece(k, p);
        const double* b = piece(k, S - 1 - p);
        for (int j = 0; j <= deg; ++j) {
            // coefficient of u^j in b(1 - u) = sum_i b_i C(i, j) (-1)^j
            double v = 0.0, mag = 0.0;
            for (int i = j; i <= deg; ++i) {
                const double term = b[i] * binomial(i, j) * ((j % 2) ? -1.0 : 1.0);
                v += term;
                mag += std::fabs(term);
            }
            if (std::fabs(v - sign * a[j]) > tol * (mag + std::fabs(a[j]) + floor)) return false;
        }
    }
    return true;
}

bool isInterpolating(const Kernel1D& k, double tol) {
    if (k.derivativeOrder() != 0) return false;
    const int S = k.support();
    const double floor = std::max(1.0, maxAbsCoef(k));
    for (int p = 0; p < S; ++p) {
        const double want = (p == S / 2) ? 1.0 : 0.0;  // x = -S/2 + p
        if (std::fabs(piece(k, p)[0] - want) > tol * floor) return false;
    }
    return true;
}

KernelProperties computeProperties(const Kernel1D& k, double tol) {
    KernelProperties r;
    r.support = k.support();
    r.degree = k.degree();
    r.derivativeOrder = k.derivativeOrder();
    const double floor = maxAbsCoef(k);
    const int n = k.degree() + 1;
    for (int p = 0; p < k.support(); ++p) {
        for (int i = 0; i < n; ++i) {
            if (std::fabs(piece(k, p)[i]) > tol * floor) r.effectiveDegree = std::max(r.effectiveDegree, i);
        }
    }
    r.effectiveSupport = k.support();
    auto pieceZero = [&](int p) {
        for (int i = 0; i < n; ++i) {
            if (std::fabs(piece(k, p)[i]) > tol * floor) return false;
        }
        return true;
    };
    while (r.effectiveSupport > 2) {
        const int outer = (k.support() - r.effectiveSupport) / 2;
        if (!pieceZero(outer) || !pieceZero(k.support() - 1 - outer)) break;
        r.effectiveSupport -= 2;
    }
    r.accuracy = accuracyOrder(k, tol);
    r.continuity = continuityOrder(k, tol);
    r.symmetric = isSymmetric(k, tol);
    r.interpolating = isInterpolating(k, tol);
    r.integral = kernelIntegral(k);
    r.moment = kernelMoment(k, k.derivativeOrder());
    if (r.accuracy > 0) {
        std::vector<double> mag;
        const std::vector<double> a =
            errorCoefficient(k, k.derivativeOrder() + r.accuracy, &mag);
        double mx = 0.0;
        for (int s = 0; s <= 1000; ++s) {
            const double t = s / 1000.0;
            double v = 0.0;
            for (int j = static_cast<int>(a.size()) - 1; j >= 0; --j) v = v * t + a[j];
            mx = std::max(mx, std::fabs(v));
        }
        r.leadingError = mx;
        r.leadingErrorConstant = true;
        for (std::size_t j = 1; j < a.size(); ++j) {
            if (std::fabs(a[j]) > tol * (mag[j] + floor)) r.leadingErrorConstant = false;
        }
    }
    return r;
}

std::string KernelProperties::describe() const {
    std::ostringstream os;
    os << derivativeOrder << "-D, ";
    if (continuity < 0) {
        os << "discontinuous";
    } else {
        os << "C" << continuity;
    }
    os << ", " << accuracy << "-EF";
    if (interpolating) os << ", interpolating";
    os << ", S=" << effectiveSupport << ", degree " << effectiveDegree;
    return os.str();
}

}  // namespace curvflow::curvature
