// SPDX-License-Identifier: Apache-2.0
// One property test over every kernel that exists (registeredKernelSpecs()), plus the
// documented accuracy / continuity of each named kernel, computed from its table.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <string>

#include "curvature/kernel.h"
#include "curvature/kernel_properties.h"

using namespace curvflow::curvature;

namespace {

double factorial(int n) {
    double f = 1.0;
    for (int i = 2; i <= n; ++i) f *= i;
    return f;
}

double maxAbsCoef(const Kernel1D& k) {
    double m = 0.0;
    for (double c : k.coefficients()) m = std::max(m, std::fabs(c));
    return m;
}

/// "tmf:D,C,A[,a][:dN]" -> D (-1 for n), C (-1 for n), A, N; false when not a tmf spec.
bool parseTmf(const std::string& spec, int& D, int& C, int& A, int& order) {
    if (spec.rfind("tmf:", 0) != 0) return false;
    std::string body = spec.substr(4);
    order = 0;
    const std::size_t dpos = body.find(":d");
    if (dpos != std::string::npos) {
        order = std::stoi(body.substr(dpos + 2));
        body = body.substr(0, dpos);
    }
    char d = 0, c = 0;
    EXPECT_EQ(std::sscanf(body.c_str(), "%c,%c,%d", &d, &c, &A), 3) << spec;
    D = d == 'n' ? -1 : d - '0';
    C = c == 'n' ? -1 : c - '0';
    return true;
}

}  // namespace

TEST(KernelProperties, EveryRegisteredKernel) {
    const std::vector<std::string> specs = registeredKernelSpecs();
    ASSERT_GT(specs.size(), 150u);
    for (const std::string& spec : specs) {
        SCOPED_TRACE(spec);
        const Kernel1D k = Kernel1D::fromSpec(spec);
        const KernelProperties p = computeProperties(k);
        const int d = k.derivativeOrder();

        // the spec round-trips, and so does the raw table
        EXPECT_EQ(Kernel1D::fromSpec(k.spec()), k);
        const Kernel1D raw(k.support(), k.degree(), k.coefficients(), d);
        EXPECT_EQ(Kernel1D::fromSpec(raw.spec()), k);

        // the table's derivative is the kernel's derivative (central differences away from
        // the knots, where every kernel is a polynomial)
        const Kernel1D dk = k.derivative();
        EXPECT_EQ(dk.derivativeOrder(), d + 1);
        const double h = 1e-5;
        const double fdTol = 1e-6 * (1.0 + maxAbsCoef(k) * std::pow(k.degree() + 1, 3));
        for (int s = 0; s < 200; ++s) {
            const double x = -0.5 * k.support() + (s + 0.5) * k.support() / 200.0;
            if (std::fabs(x - std::round(x)) < 2 * h) continue;
            const double fd = (k(x + h) - k(x - h)) / (2 * h);
            EXPECT_NEAR(dk(x), fd, fdTol) << "x = " << x;
        }

        // integral and moment: a d-derivative filter integrates x^d to (-1)^d d!, and
        // (d >= 1) integrates to 0; the value filters integrate to 1
        EXPECT_NEAR(p.integral, d == 0 ? 1.0 : 0.0, 1e-12);
        EXPECT_NEAR(p.moment, (d % 2 ? -1.0 : 1.0) * factorial(d), 1e-11);
        EXPECT_TRUE(p.symmetric);
        EXPECT_LE(p.effectiveSupport, k.support());
        EXPECT_LE(k.support(), 8) << "the probe supports S <= 8";
        EXPECT_LE(k.degree(), 15) << "the probe supports degree <= 15";

        // k-EF means exact d-th derivatives of every polynomial of degree < d + k: check it
        // on the samples of such polynomials, at random offsets (an independent oracle of the
        // error-coefficient algebra)
        for (int deg = 0; p.accuracy > 0 && deg < d + p.accuracy && deg <= 8; ++deg) {
            for (double t : {0.0, 0.137, 0.5, 0.81}) {
                // f(x) = (x - 0.3)^deg ; f^(d)(t) = deg!/(deg-d)! (t - 0.3)^(deg-d)
                double got = 0.0;
                for (int j = -k.support() / 2 + 1; j <= k.support() / 2; ++j) {
                    got += std::pow(j - 0.3, deg) * k(t - j);
                }
                const double want = deg < d ? 0.0
                                            : factorial(deg) / factorial(deg - d) *
                                                  std::pow(t - 0.3, deg - d);
                EXPECT_NEAR(got, want, 1e-10 * (1.0 + std::pow(0.5 * k.support() + 1.0, deg)))
                    << "degree " << deg << " at t = " << t;
            }
        }

        // claims
        int D, C, A, order;
        if (parseTmf(spec, D, C, A, order)) {
            // Möller's tmf:D,C,A: derivative D, at least C^C, at least A-EF (tables from Teem)
            EXPECT_EQ(d, std::max(D, 0) + order);
            if (order == 0) {
                EXPECT_GE(p.accuracy, A);
                EXPECT_GE(p.continuity, C);
                if (D == 0) {
                    EXPECT_TRUE(p.interpolating);
                }
            } else {
                const KernelProperties base = computeProperties(
                    Kernel1D::fromSpec(spec.substr(0, spec.find(":d"))));
                EXPECT_EQ(p.continuity, base.continuity - order);
                EXPECT_GE(p.accuracy, base.accuracy - order);
            }
        } else if (spec.find(":d") != std::string::npos) {
            // differentiating a C^M, k-EF filter N times gives a C^(M-N), >= (k-N)-EF filter
            const std::size_t pos = spec.rfind(":d");
            const int n = std::stoi(spec.substr(pos + 2));
            const KernelProperties base = computeProperties(Kernel1D::fromSpec(spec.substr(0, pos)));
            EXPECT_EQ(p.continuity, base.continuity - n);
            EXPECT_GE(p.accuracy, base.accuracy - n);
        }
    }
}

namespace {
struct Claim {
    int derivative, continuity, accuracy, effectiveSupport;
    bool interpolating;
};
}  // namespace

// The documented properties of the named kernels (docs/curvature.md, kernels and filter
// sets), as computed from their tables. Möller's notation: d-D, C^M, k-EF.
TEST(KernelProperties, DocumentedNamedKernels) {
    const std::map<std::string, Claim> claims = {
        {"tent", {0, 0, 2, 2, true}},
        {"bspline3", {0, 2, 2, 4, false}},
        {"bspline3:d1", {1, 1, 2, 4, false}},
        {"bspline3:d2", {2, 0, 2, 4, false}},
        {"bspline5", {0, 4, 2, 6, false}},
        {"bspline5:d1", {1, 3, 2, 6, false}},
        {"bspline5:d2", {2, 2, 2, 6, false}},
        {"ctmr", {0, 1, 3, 4, true}},
        {"ctmr:d1", {1, 0, 2, 4, false}},
        {"ctmr:d2", {2, -1, 1, 4, false}},
        {"c4hexic", {0, 4, 4, 6, false}},
        {"c4hexic:d1", {1, 3, 3, 6, false}},
        {"c4hexic:d2", {2, 2, 2, 6, false}},
        {"bc:1/3,1/3", {0, 1, 2, 4, false}},
        {"bc:0,0", {0, 1, 1, 2, true}},
        // paper Fig. 3(b): 0-D C3 4-EF (degree 6), 1-D C3 4-EF (degree 6), 2-D C3 4-EF (degree 5)
        {"tmf:0,3,4", {0, 3, 4, 6, true}},
        {"tmf:1,3,4", {1, 3, 4, 6, false}},
        {"tmf:2,3,4", {2, 3, 4, 8, false}},
    };
    for (const auto& [spec, c] : claims) {
        SCOPED_TRACE(spec);
        const KernelProperties p = computeProperties(Kernel1D::fromSpec(spec));
        EXPECT_EQ(p.derivativeOrder, c.derivative);
        EXPECT_EQ(p.continuity, c.continuity);
        EXPECT_EQ(p.accuracy, c.accuracy);
        EXPECT_EQ(p.effectiveSupport, c.effectiveSupport);
        EXPECT_EQ(p.interpolating, c.interpolating);
    }
    EXPECT_EQ(computeProperties(Kernel1D::fromSpec("tmf:0,3,4")).effectiveDegree, 6);
    EXPECT_EQ(computeProperties(Kernel1D::fromSpec("tmf:1,3,4")).effectiveDegree, 6);
    EXPECT_EQ(computeProperties(Kernel1D::fromSpec("tmf:2,3,4")).effectiveDegree, 5);
}

TEST(KernelProperties, ErrorCoefficientsOfTent) {
    // tent: a_0 = 1, a_1 = 0, a_2(t) = t(1-t)/2 (Möller et al. 1998)
    const Kernel1D tent = Kernel1D::fromSpec("tent");
    const std::vector<double> a0 = errorCoefficient(tent, 0);
    const std::vector<double> a1 = errorCoefficient(tent, 1);
    const std::vector<double> a2 = errorCoefficient(tent, 2);
    EXPECT_NEAR(a0[0], 1.0, 1e-15);
    for (std::size_t j = 1; j < a0.size(); ++j) EXPECT_NEAR(a0[j], 0.0, 1e-15);
    for (double v : a1) EXPECT_NEAR(v, 0.0, 1e-15);
    ASSERT_GE(a2.size(), 3u);
    EXPECT_NEAR(a2[0], 0.0, 1e-15);
    EXPECT_NEAR(a2[1], 0.5, 1e-15);
    EXPECT_NEAR(a2[2], -0.5, 1e-15);
    const KernelProperties p = computeProperties(tent);
    EXPECT_NEAR(p.leadingError, 0.125, 1e-12);
    EXPECT_FALSE(p.leadingErrorConstant);
    // cubic B-spline: constant leading error a_2 = 1/6 (it blurs x^2 by 1/3)
    const KernelProperties b = computeProperties(Kernel1D::fromSpec("bspline3"));
    EXPECT_TRUE(b.leadingErrorConstant);
    EXPECT_NEAR(b.leadingError, 1.0 / 6, 1e-12);
}

TEST(KernelProperties, DetectsBrokenTables) {
    // a perturbed Catmull-Rom loses interpolation, continuity and accuracy
    Kernel1D k = Kernel1D::fromSpec("ctmr");
    std::vector<double> c = k.coefficients();
    c[0 * 4 + 0] += 1e-6;  // piece 0 no longer meets zero at x = -2
    const Kernel1D bad(4, 3, c, 0);
    const KernelProperties p = computeProperties(bad);
    EXPECT_EQ(p.continuity, -1);
    EXPECT_EQ(p.accuracy, 0);
    EXPECT_FALSE(p.symmetric);
    EXPECT_EQ(p.describe().find("discontinuous") != std::string::npos, true);
    // a tolerance loose enough forgives it
    EXPECT_EQ(continuityOrder(bad, 1e-5), 1);
}
