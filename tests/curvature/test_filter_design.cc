// SPDX-License-Identifier: Apache-2.0
// The filter-design solver (Möller 1999; paper Sec. 4): solved filters meet their constraints,
// classic kernels are found where the constraints pin them down, impossible requests say so.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "curvature/filter_design.h"
#include "curvature/kernel.h"
#include "curvature/kernel_properties.h"
#include "curvature/util/error.h"

using namespace curvflow;
using namespace curvflow::curvature;

namespace {

FilterDesignSpec request(int d, int C, int A, int S, int N, bool interp = false) {
    FilterDesignSpec s;
    s.derivative = d;
    s.continuity = C;
    s.accuracy = A;
    s.support = S;
    s.degree = N;
    s.interpolating = interp;
    return s;
}

double maxCoefDiff(const Kernel1D& a, const Kernel1D& b) {
    EXPECT_EQ(a.support(), b.support());
    EXPECT_EQ(a.degree(), b.degree());
    double m = 0.0;
    for (std::size_t i = 0; i < a.coefficients().size(); ++i) {
        m = std::max(m, std::fabs(a.coefficients()[i] - b.coefficients()[i]));
    }
    return m;
}

/// Every solved filter meets what was asked, by the independent property code.
void expectMeets(const FilterDesignSpec& s, const FilterDesignResult& r) {
    ASSERT_TRUE(r.ok()) << s.spec() << ": " << r.reason;
    EXPECT_LE(r.residual, 1e-10);
    EXPECT_LE(designResidual(s, r.kernel), 1e-10);
    const KernelProperties p = computeProperties(r.kernel, 1e-9);
    EXPECT_EQ(p.derivativeOrder, s.derivative);
    EXPECT_GE(p.accuracy, s.accuracy);
    EXPECT_GE(p.continuity, s.continuity);
    EXPECT_TRUE(p.symmetric);
    if (s.interpolating) {
        EXPECT_TRUE(p.interpolating);
    }
    EXPECT_EQ(r.kernel.spec(), s.spec());
    EXPECT_EQ(r.freeParameters, r.unknowns - r.rank);
}

}  // namespace

TEST(FilterDesign, SweepMeetsConstraints) {
    // every (d, C, A) on supports 2..8 and degrees up to 7 that has a solution meets it;
    // those that have none say why
    int solved = 0, impossible = 0;
    for (int d = 0; d <= 2; ++d) {
        for (int C = -1; C <= 3; ++C) {
            for (int A = 1; A <= 4; ++A) {
                for (int S = 2; S <= 8; S += 2) {
                    for (int N = 1; N <= 7; N += 2) {
                        for (bool interp : {false, true}) {
                            if (interp && d != 0) continue;
                            const FilterDesignSpec s = request(d, C, A, S, N, interp);
                            SCOPED_TRACE(s.spec());
                            const FilterDesignResult r = designFilter(s);
                            if (r.ok()) {
                                expectMeets(s, r);
                                ++solved;
                            } else {
                                EXPECT_EQ(r.status, FilterDesignStatus::NoSolution);
                                EXPECT_NE(r.reason.find("no "), std::string::npos);
                                ++impossible;
                            }
                            // the lower bound on support is necessary (paper Sec. 4)
                            if (S < d + A) {
                                EXPECT_FALSE(r.ok());
                            }
                        }
                    }
                }
            }
        }
    }
    EXPECT_GT(solved, 200);
    EXPECT_GT(impossible, 50);
}

TEST(FilterDesign, FindsClassicKernels) {
    // tent: the only 2-sample C0 linear value filter
    {
        const FilterDesignResult r = designFilter(request(0, 0, 1, 2, 1));
        expectMeets(request(0, 0, 1, 2, 1), r);
        EXPECT_EQ(r.freeParameters, 0);
        EXPECT_LT(maxCoefDiff(r.kernel, Kernel1D::fromSpec("tent")), 1e-14);
    }
    // cubic B-spline: the only 4-sample C2 cubic (value, 1-EF suffices; it is 2-EF)
    {
        const FilterDesignSpec s = request(0, 2, 1, 4, 3);
        const FilterDesignResult r = designFilter(s);
        expectMeets(s, r);
        EXPECT_EQ(r.freeParameters, 0);
        EXPECT_LT(maxCoefDiff(r.kernel, Kernel1D::fromSpec("bspline3")), 1e-14);
        EXPECT_EQ(computeProperties(r.kernel).accuracy, 2);
    }
    // Catmull-Rom: the only 4-sample interpolating C1 3-EF cubic
    {
        const FilterDesignSpec s = request(0, 1, 3, 4, 3, true);
        const FilterDesignResult r = designFilter(s);
        expectMeets(s, r);
        EXPECT_EQ(r.freeParameters, 0);
        EXPECT_LT(maxCoefDiff(r.kernel, Kernel1D::fromSpec("ctmr")), 1e-14);
    }
    // already 2-EF pins Catmull-Rom down among the interpolating C1 cubics ...
    {
        const FilterDesignSpec s = request(0, 1, 2, 4, 3, true);
        const FilterDesignResult r = designFilter(s);
        expectMeets(s, r);
        EXPECT_EQ(r.freeParameters, 0);
        EXPECT_LT(maxCoefDiff(r.kernel, Kernel1D::fromSpec("ctmr")), 1e-14);
    }
    // ... while the 1-EF ones are Keys' one-parameter family (bc:0,C: B = 0): one free
    // parameter; every member meets the constraints
    {
        const FilterDesignSpec s = request(0, 1, 1, 4, 3, true);
        const FilterDesignResult r = designFilter(s);
        expectMeets(s, r);
        EXPECT_EQ(r.freeParameters, 1);
        for (const char* member : {"bc:0,0", "bc:0,1/2", "bc:0,1", "bc:0,3/4"}) {
            EXPECT_LE(designResidual(s, Kernel1D::fromSpec(member)), 1e-14) << member;
        }
        // and the least-noise member is one of them: its C is fixed by k(1.5)
        const double k15 = r.kernel(1.5);  // bc:0,C at 1.5 = -C/8
        char buf[64];
        std::snprintf(buf, sizeof buf, "bc:0,%.17g", -8 * k15);
        const Kernel1D keys = Kernel1D::fromSpec(buf);
        EXPECT_LT(maxCoefDiff(r.kernel, keys), 1e-9);
    }
    // c4hexic: the 6-sample C4 hexic value filter that is 4-EF (Teem's nrrdKernelC4Hexic)
    {
        const FilterDesignSpec s = request(0, 4, 4, 6, 6);
        const FilterDesignResult r = designFilter(s);
        expectMeets(s, r);
        EXPECT_EQ(r.freeParameters, 0);
        EXPECT_LT(maxCoefDiff(r.kernel, Kernel1D::fromSpec("c4hexic")), 1e-11);
    }
    // the B-spline's first derivative: the only 4-sample C1 quadratic 1-D filter
    {
        const FilterDesignSpec s = request(1, 1, 1, 4, 2);
        const FilterDesignResult r = designFilter(s);
        expectMeets(s, r);
        EXPECT_EQ(r.freeParameters, 0);
        EXPECT_LT(maxCoefDiff(r.kernel, Kernel1D::fromSpec("bspline3:d1")), 1e-14);
    }
}

TEST(FilterDesign, ReproducesEveryUniqueTmfMember) {
    // Möller's tabulated family: where the constraints (D, C, A, support and degree of the
    // table) leave no freedom, the solver returns the same table; every member meets them
    int unique = 0;
    for (const char* D : {"n", "0", "1", "2"}) {
        for (const char* C : {"n", "0", "1", "2", "3"}) {
            for (int A = 1; A <= 4; ++A) {
                const std::string spec = std::string("tmf:") + D + "," + C + "," + std::to_string(A);
                SCOPED_TRACE(spec);
                const Kernel1D t = Kernel1D::fromSpec(spec);
                const std::string dspec = std::string("design:") + D + "," + C + "," +
                                          std::to_string(A) + "," + std::to_string(t.support()) +
                                          "," + std::to_string(t.degree());
                const FilterDesignSpec s = FilterDesignSpec::parseArgs(dspec.substr(7));
                EXPECT_LE(designResidual(s, t), 1e-13);
                const FilterDesignResult r = designFilter(s);
                ASSERT_TRUE(r.ok()) << r.reason;
                if (r.freeParameters == 0) {
                    ++unique;
                    EXPECT_LT(maxCoefDiff(r.kernel, t), 1e-10);
                }
            }
        }
    }
    EXPECT_EQ(unique, 71);
}

TEST(FilterDesign, Fig3bSetIsUnique) {
    // paper Fig. 3(b): 0-D C3 4-EF degree 6, 1-D C3 4-EF degree 6, 2-D C3 4-EF degree 5
    const FilterSet fig3b = FilterSet::fromSpec("moller8");
    const FilterSet solved = FilterSet::fromSpec("design:0,3,4,6,6/design:1,3,4,6,6/design:2,3,4,8,5");
    EXPECT_LT(maxCoefDiff(fig3b.value, solved.value), 1e-12);
    EXPECT_LT(maxCoefDiff(fig3b.d1, solved.d1), 1e-12);
    EXPECT_LT(maxCoefDiff(fig3b.d2, solved.d2), 1e-12);
}

TEST(FilterDesign, ChoiceAmongInfinitelyMany) {
    // 6-sample C1 cubic 1-D 3-EF filters: one free parameter (Teem's tmf:1,0,3 'a')
    FilterDesignSpec s = request(1, 0, 3, 6, 2);
    const FilterDesignResult quiet = designFilter(s);
    expectMeets(s, quiet);
    EXPECT_EQ(quiet.freeParameters, 1);
    s.choice = FilterDesignSpec::Choice::MinimumCoefficientNorm;
    const FilterDesignResult small = designFilter(s);
    expectMeets(s, small);
    EXPECT_EQ(small.kernel.spec(), "design:1,0,3,6,2,norm");
    // least noise gain really is least: no member of the family does better
    EXPECT_LE(quiet.noiseGain, small.noiseGain + 1e-15);
    for (double a : {-0.2, -1.0 / 12, 0.0, 0.1, 0.3}) {
        const Kernel1D member = Kernel1D::fromSpec("tmf:1,0,3," + std::to_string(a));
        EXPECT_LE(designResidual(s, member), 1e-13);
        double gain = 0.0;
        for (int i = 0; i < 60000; ++i) {
            const double x = -3.0 + (i + 0.5) * 6.0 / 60000;
            gain += member(x) * member(x) * 6.0 / 60000;
        }
        EXPECT_LE(quiet.noiseGain, gain + 1e-6) << "a = " << a;
    }
    // the spec names the choice and round-trips
    EXPECT_EQ(Kernel1D::fromSpec("design:1,0,3,6,2,norm"), small.kernel);
    EXPECT_EQ(Kernel1D::fromSpec("design:1,0,3,6,2"), quiet.kernel);
}

TEST(FilterDesign, LowestFeasibleDegree) {
    // design:D,C,A,S without N: the lowest degree that admits a solution
    const Kernel1D cr = Kernel1D::fromSpec("design:0,1,3,4");
    EXPECT_EQ(cr.degree(), 3);
    EXPECT_EQ(cr.spec(), "design:0,1,3,4");
    EXPECT_EQ(Kernel1D::fromSpec(cr.spec()), cr);
    EXPECT_LT(maxCoefDiff(cr, Kernel1D::fromSpec("ctmr")), 1e-14);
    const Kernel1D b3 = Kernel1D::fromSpec("design:n,2,1,4");
    EXPECT_LT(maxCoefDiff(b3, Kernel1D::fromSpec("bspline3")), 1e-14);
    // paper Fig. 3(c)'s value filter: 4-sample interpolating C3 3-EF needs degree 7
    const Kernel1D v = Kernel1D::fromSpec("design:0,3,3,4:d1");
    EXPECT_EQ(v.degree(), 6);
    EXPECT_LT(maxCoefDiff(v, Kernel1D::fromSpec("tmf:0,3,3:d1")), 1e-10);
    const FilterDesignResult r = designFilter(FilterDesignSpec::parseArgs("2,3,3,6"));
    ASSERT_TRUE(r.ok()) << r.reason;
    EXPECT_LE(designResidual(FilterDesignSpec::parseArgs("2,3,3,6"), r.kernel), 1e-10);
    // the only 4-sample 2-EF second-derivative filter is the B-spline's (moller4's d2)
    for (int N = 1; N <= 7; ++N) {
        const FilterDesignResult d2 =
            designFilter(FilterDesignSpec::parseArgs("2,n,2,4," + std::to_string(N)));
        ASSERT_TRUE(d2.ok()) << d2.reason;
        EXPECT_EQ(d2.freeParameters, 0) << "degree " << N;
        for (double x = -2.0; x < 2.0; x += 0.05) {
            EXPECT_NEAR(d2.kernel(x), Kernel1D::fromSpec("bspline3:d2")(x), 1e-11);
        }
    }
    EXPECT_FALSE(designFilter(FilterDesignSpec::parseArgs("2,1,2,4")).ok());
    const FilterDesignResult bad = designFilter(FilterDesignSpec::parseArgs("2,0,4,4"));
    EXPECT_EQ(bad.status, FilterDesignStatus::NoSolution);
    EXPECT_NE(bad.reason.find("any degree up to 15"), std::string::npos) << bad.reason;
    EXPECT_NE(bad.reason.find("S >= d + k = 6"), std::string::npos) << bad.reason;
}

TEST(FilterDesign, LeastNoiseGainIsStationary) {
    // the least-noise filter q is orthogonal (in L2) to every direction that stays feasible,
    // e.g. the difference to the least-coefficient-norm solution: int q (n - q) = 0
    auto inner = [](const Kernel1D& a, const Kernel1D& b) {
        const int n1 = a.degree() + 1;
        double v = 0.0;
        for (int p = 0; p < a.support(); ++p) {
            for (int i = 0; i < n1; ++i) {
                for (int j = 0; j < n1; ++j) {
                    v += a.coefficients()[p * n1 + i] * b.coefficients()[p * n1 + j] / (i + j + 1);
                }
            }
        }
        return v;
    };
    int tested = 0;
    for (const char* spec : {"n,n,3,4,2", "0,3,2,4,7", "1,n,4,6,3", "2,1,4,8,3", "1,0,3,8,5",
                             "0,1,2,6,3", "2,2,3,8,5"}) {
        SCOPED_TRACE(spec);
        FilterDesignSpec s = FilterDesignSpec::parseArgs(spec);
        const FilterDesignResult q = designFilter(s);
        s.choice = FilterDesignSpec::Choice::MinimumCoefficientNorm;
        const FilterDesignResult n = designFilter(s);
        ASSERT_TRUE(q.ok() && n.ok());
        ASSERT_GT(q.freeParameters, 0);
        std::vector<double> diff(q.kernel.coefficients().size());
        for (std::size_t i = 0; i < diff.size(); ++i) {
            diff[i] = n.kernel.coefficients()[i] - q.kernel.coefficients()[i];
        }
        const Kernel1D d(s.support, s.degree, diff, s.derivative);
        const double dd = inner(d, d), qq = inner(q.kernel, q.kernel);
        if (dd < 1e-20) continue;  // both choices agree
        EXPECT_LE(std::fabs(inner(q.kernel, d)), 1e-9 * std::sqrt(qq * dd));
        EXPECT_NEAR(q.noiseGain, qq, 1e-12 * qq);
        EXPECT_LT(q.noiseGain, n.noiseGain);
        ++tested;
    }
    EXPECT_GE(tested, 5);
}

TEST(FilterDesign, ImpossibleRequestsExplainThemselves) {
    // support below d + k
    FilterDesignResult r = designFilter(request(2, 1, 4, 4, 3));
    EXPECT_EQ(r.status, FilterDesignStatus::NoSolution);
    EXPECT_NE(r.reason.find("support S >= d + k = 6"), std::string::npos) << r.reason;
    // C2 4-sample cubics are B-splines: not interpolating, not 3-EF
    r = designFilter(request(0, 2, 3, 4, 3));
    EXPECT_EQ(r.status, FilterDesignStatus::NoSolution);
    EXPECT_NE(r.reason.find("feasible with"), std::string::npos) << r.reason;
    EXPECT_NE(r.reason.find("accuracy 2-EF"), std::string::npos) << r.reason;
    r = designFilter(request(0, 2, 1, 4, 3, true));
    EXPECT_EQ(r.status, FilterDesignStatus::NoSolution);
    EXPECT_NE(r.reason.find("non-interpolating"), std::string::npos) << r.reason;
    // malformed requests
    EXPECT_EQ(designFilter(request(0, 0, 1, 3, 1)).status, FilterDesignStatus::Invalid);
    EXPECT_EQ(designFilter(request(1, 0, 1, 4, 3, true)).status, FilterDesignStatus::Invalid);
    EXPECT_EQ(designFilter(request(0, 0, 0, 4, 3)).status, FilterDesignStatus::Invalid);
    EXPECT_THROW(designFilterOrThrow(request(0, 2, 3, 4, 3)), ConfigError);
    EXPECT_THROW(Kernel1D::fromSpec("design:0,1,3"), ConfigError);
    EXPECT_THROW(Kernel1D::fromSpec("design:2,1,4,4"), ConfigError);  // no degree helps: S < d+k
    EXPECT_THROW(Kernel1D::fromSpec("design:0,1,3,5,3"), ConfigError);
    EXPECT_THROW(Kernel1D::fromSpec("design:0,1,3,4,3,best"), ConfigError);
}
