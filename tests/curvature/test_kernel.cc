// SPDX-License-Identifier: Apache-2.0
// Kernel specs (parse, print, aliases, errors), weights, and filter sets.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "curvature/kernel.h"
#include "curvature/kernel_properties.h"
#include "curvature/util/error.h"

using namespace curvflow;
using namespace curvflow::curvature;

namespace {
double maxDiff(const Kernel1D& a, const Kernel1D& b) {
    EXPECT_EQ(a.support(), b.support());
    double m = 0.0;
    for (int s = 0; s <= 4000; ++s) {
        const double x = -0.5 * a.support() - 0.25 + s * (a.support() + 0.5) / 4000.0;
        m = std::max(m, std::fabs(a(x) - b(x)));
    }
    return m;
}
}  // namespace

TEST(Kernel, ClosedFormsAtSamplePoints) {
    const Kernel1D b3 = Kernel1D::fromSpec("bspline3");
    EXPECT_DOUBLE_EQ(b3(0.0), 2.0 / 3);
    EXPECT_DOUBLE_EQ(b3(1.0), 1.0 / 6);
    EXPECT_DOUBLE_EQ(b3(-1.0), 1.0 / 6);
    EXPECT_NEAR(b3(1.5), 0.125 / 6, 1e-16);
    EXPECT_EQ(b3(2.0), 0.0);
    const Kernel1D b5 = Kernel1D::fromSpec("bspline5");
    EXPECT_NEAR(b5(0.0), 11.0 / 20, 1e-15);
    EXPECT_NEAR(b5(1.0), 13.0 / 60, 1e-15);
    EXPECT_NEAR(b5(2.0), 1.0 / 120, 1e-15);
    EXPECT_NEAR(b5(-2.5), std::pow(0.5, 5) / 120, 1e-15);
    const Kernel1D c4 = Kernel1D::fromSpec("c4hexic");
    EXPECT_NEAR(c4(0.0), 69.0 / 80, 1e-15);
    // |x| in [1,2) and [2,3) pieces agree at the knots (C4 means the values do too)
    EXPECT_NEAR(c4(1.0), 3.0 / 160 + 35.0 / 8 - 341.0 / 32 + 10 - 147.0 / 32 + 25.0 / 24 - 3.0 / 32,
                1e-14);
    const Kernel1D cr = Kernel1D::fromSpec("ctmr");
    EXPECT_DOUBLE_EQ(cr(0.0), 1.0);
    EXPECT_NEAR(cr(0.5), 0.5625, 1e-15);
    EXPECT_NEAR(cr(1.5), -0.0625, 1e-15);
}

TEST(Kernel, BCFamilyContainsClassics) {
    EXPECT_LT(maxDiff(Kernel1D::fromSpec("bc:1,0"), Kernel1D::fromSpec("bspline3")), 1e-15);
    EXPECT_LT(maxDiff(Kernel1D::fromSpec("bc:0,1/2"), Kernel1D::fromSpec("ctmr")), 1e-15);
    EXPECT_LT(maxDiff(Kernel1D::fromSpec("bc:0,0.5"), Kernel1D::fromSpec("ctmr")), 1e-15);
    // fractions are printed back as fractions, so specs stay short and exact
    EXPECT_EQ(Kernel1D::fromSpec("bc:0.3333333333333333,1/3").spec(), "bc:1/3,1/3");
    EXPECT_EQ(Kernel1D::fromSpec("bc: 0.5 , 0.25 :d2").spec(), "bc:1/2,1/4:d2");
    EXPECT_EQ(Kernel1D::fromSpec("bc:0.123456789,0").spec(), "bc:0.123456789,0");
    EXPECT_EQ(Kernel1D::fromSpec(Kernel1D::fromSpec("bc:0.123456789,0").spec()),
              Kernel1D::fromSpec("bc:0.123456789,0"));
}

TEST(Kernel, SpecsRoundTripAndDerivativesChain) {
    for (const char* spec : {"tent", "bspline3:d2", "ctmr:d1", "tmf:n,3,4", "tmf:1,0,3,1/12:d1",
                             "bc:1/3,1/3:d1", "c4hexic:d2", "design:0,1,3,4,3:d1"}) {
        SCOPED_TRACE(spec);
        const Kernel1D k = Kernel1D::fromSpec(spec);
        EXPECT_EQ(k.spec(), spec);
        EXPECT_EQ(Kernel1D::fromSpec(k.spec()), k);
    }
    EXPECT_EQ(Kernel1D::fromSpec("bspline3").derivative().derivative(),
              Kernel1D::fromSpec("bspline3:d2"));
    EXPECT_EQ(Kernel1D::fromSpec("bspline3:d1").derivative().spec(), "bspline3:d2");
    EXPECT_EQ(Kernel1D::fromSpec("bspline3:d1:d1"), Kernel1D::fromSpec("bspline3:d2"));
    // default free parameter is dropped from the name; a tmf member without one ignores it
    EXPECT_EQ(Kernel1D::fromSpec("tmf:1,0,3,0").spec(), "tmf:1,0,3");
    EXPECT_EQ(Kernel1D::fromSpec("tmf:1,0,2,0.1").spec(), "tmf:1,0,2");
    EXPECT_EQ(Kernel1D::fromSpec("tmf:-1,-1,3").spec(), "tmf:n,n,3");
}

TEST(Kernel, TeemAliasesAndNames) {
    EXPECT_EQ(Kernel1D::fromSpec("bspln3"), Kernel1D::fromSpec("bspline3"));
    EXPECT_EQ(Kernel1D::fromSpec("bspln3dd"), Kernel1D::fromSpec("bspline3:d2"));
    EXPECT_EQ(Kernel1D::fromSpec("c4hexicd"), Kernel1D::fromSpec("c4hexic:d1"));
    EXPECT_EQ(Kernel1D::fromSpec("ctmrdd").spec(), "ctmr:d2");
    EXPECT_EQ(teemKernelSpec(Kernel1D::fromSpec("bspline3:d2")), "bspln3dd");
    EXPECT_EQ(teemKernelSpec(Kernel1D::fromSpec("c4hexic:d1")), "c4hexicd");
    EXPECT_EQ(teemKernelSpec(Kernel1D::fromSpec("ctmr")), "ctmr");
    EXPECT_EQ(teemKernelSpec(Kernel1D::fromSpec("bc:1/2,1/4:d1")), "cubicd:0.5,0.25");
    EXPECT_EQ(teemKernelSpec(Kernel1D::fromSpec("tmf:2,3,4")), "tmf:2,3,4");
    EXPECT_EQ(teemKernelSpec(Kernel1D::fromSpec("tmf:n,1,4,1/36")),
              "tmf:n,1,4,0.027777777777777776");
    EXPECT_EQ(teemKernelSpec(Kernel1D::fromSpec("tmf:2,3,4:d1")), "");
    EXPECT_EQ(teemKernelSpec(Kernel1D::fromSpec("design:0,1,3,4,3")), "");
}

TEST(Kernel, BadSpecsSayWhatIsWrong) {
    auto message = [](const char* spec) {
        try {
            Kernel1D::fromSpec(spec);
        } catch (const ConfigError& e) {
            return std::string(e.what());
        }
        return std::string("no error");
    };
    EXPECT_NE(message("bspline4").find("known kernels"), std::string::npos);
    EXPECT_NE(message("bc:1").find("bc:B,C"), std::string::npos);
    EXPECT_NE(message("bc:x,1").find("not a number"), std::string::npos);
    EXPECT_NE(message("bc:1/0,1").find("divides by zero"), std::string::npos);
    EXPECT_NE(message("tmf:3,1,1").find("derivative D"), std::string::npos);
    EXPECT_NE(message("tmf:1,4,1").find("continuity C"), std::string::npos);
    EXPECT_NE(message("tmf:1,1,5").find("accuracy A"), std::string::npos);
    EXPECT_NE(message("tent:x").find("takes no parameters"), std::string::npos);
    // the table derivative of a discontinuous kernel is not its derivative
    EXPECT_NE(message("tmf:n,n,1:d1").find("discontinuous"), std::string::npos);
    EXPECT_NE(message("ctmr:d3").find("discontinuous"), std::string::npos);
    EXPECT_NE(message("design:0,3,4,4,3").find("no 0-D interpolating"), std::string::npos);
    EXPECT_NE(message("poly:4,3,0:1 2 3").find("expected support*(degree+1)"), std::string::npos);
}

TEST(Kernel, WeightsAreKernelSamples) {
    for (const char* spec : {"bspline3", "c4hexic:d1", "tmf:2,3,4", "bc:1/3,1/3:d2"}) {
        SCOPED_TRACE(spec);
        const Kernel1D k = Kernel1D::fromSpec(spec);
        const int S = k.support();
        for (double t : {0.0, 0.25, 0.5, 0.999}) {
            std::vector<double> w(S), wide(S + 4);
            k.weights(t, w.data());
            k.weightsPadded(S + 4, t, wide.data());
            for (int idx = 0; idx < S; ++idx) {
                const int j = idx - S / 2 + 1;
                EXPECT_NEAR(w[idx], k(t - j), 1e-14);
                EXPECT_EQ(wide[idx + 2], w[idx]);
            }
            EXPECT_EQ(wide[0], 0.0);
            EXPECT_EQ(wide[S + 3], 0.0);
        }
    }
}

TEST(FilterSet, NamedSets) {
    const std::vector<std::string> names = namedFilterSets();
    for (const char* want : {"bspline3", "catmull-rom", "ctmr-bspline3", "c4hexic", "moller8"}) {
        EXPECT_NE(std::find(names.begin(), names.end(), want), names.end()) << want;
    }
    for (const std::string& n : names) {
        SCOPED_TRACE(n);
        const FilterSet fs = FilterSet::fromSpec(n);
        EXPECT_EQ(FilterSet::fromSpec(fs.spec()), fs);
        EXPECT_EQ(fs.value.derivativeOrder(), 0);
        EXPECT_EQ(fs.d1.derivativeOrder(), 1);
        EXPECT_EQ(fs.d2.derivativeOrder(), 2);
        EXPECT_LE(fs.support(), 8);
    }
    const FilterSet fig3d = FilterSet::fromSpec("ctmr-bspline3");
    EXPECT_EQ(fig3d.value, Kernel1D::fromSpec("ctmr"));
    EXPECT_EQ(fig3d.d1, Kernel1D::fromSpec("bspline3:d1"));
    EXPECT_EQ(fig3d.d2, Kernel1D::fromSpec("bspline3:d2"));
    const FilterSet fig3b = FilterSet::fromSpec("moller8");
    EXPECT_EQ(fig3b.spec(), "tmf:0,3,4/tmf:1,3,4/tmf:2,3,4");
    EXPECT_EQ(fig3b.support(), 8);
    EXPECT_EQ(fig3b.radius(), 4);
    EXPECT_EQ(FilterSet::fromSpec("c4hexic").support(), 6);
    // Fig. 3(c): 4-sample, value C3 3-EF degree 7, first derivative C2 2-EF degree 4
    const FilterSet fig3c = FilterSet::fromSpec("moller4");
    EXPECT_EQ(fig3c.support(), 4);
    EXPECT_EQ(fig3c.value.degree(), 7);
    EXPECT_EQ(fig3c.d1.degree(), 4);
    EXPECT_EQ(fig3c.d2, Kernel1D::fromSpec("tmf:2,0,2"));
    double worst = 0.0;
    for (double x = -2.0; x < 2.0; x += 0.01) {
        worst = std::max(worst, std::fabs(fig3c.d2(x) - Kernel1D::fromSpec("bspline3:d2")(x)));
    }
    EXPECT_LT(worst, 1e-14);
    EXPECT_EQ(FilterSet::fromSpec("catmull-rom").spec(), "ctmr/ctmr:d1/ctmr:d2");
}

TEST(FilterSet, CustomTriples) {
    const FilterSet fs = FilterSet::fromSpec("bc:1/3,1/3/bspline3:d1/tmf:2,3,4");
    EXPECT_EQ(fs.value.spec(), "bc:1/3,1/3");
    EXPECT_EQ(fs.support(), 8);
    EXPECT_EQ(FilterSet::fromSpec(fs.spec()), fs);
    EXPECT_THROW(FilterSet::fromSpec("bspline3/bspline3/bspline3:d2"), ConfigError);
    EXPECT_THROW(FilterSet::fromSpec("bspline3/bspline3:d1"), ConfigError);
    EXPECT_THROW(FilterSet::fromSpec("nosuchset"), ConfigError);
}
