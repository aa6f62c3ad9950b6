// SPDX-License-Identifier: Apache-2.0
/// @file tests/render/test_transfer.cc
/// @brief Table interpolation, colormap signs, Eq. 5, opacity correction and the JSON format.
#include <gtest/gtest.h>

#include <cmath>

#include "curvature/util/error.h"
#include "render/transfer.h"

namespace curvflow::render {
namespace {

using curvature::Measure;
using curvature::MeasureValues;

TEST(Table, OneDimensionalLinearAndClamped) {
    const Table t = Table::make1D({Measure::K1, -1.0, 1.0}, 3, 1, {10.0, 20.0, 40.0});
    double v;
    t.lookup(-1.0, 0, &v);
    EXPECT_DOUBLE_EQ(v, 10.0);
    t.lookup(-0.5, 0, &v);
    EXPECT_DOUBLE_EQ(v, 15.0);
    t.lookup(0.75, 0, &v);
    EXPECT_DOUBLE_EQ(v, 35.0);
    t.lookup(5.0, 0, &v);  // clamped
    EXPECT_DOUBLE_EQ(v, 40.0);
    t.lookup(-5.0, 0, &v);
    EXPECT_DOUBLE_EQ(v, 10.0);
}

TEST(Table, TwoDimensionalBilinearReproducesABilinearFunction) {
    // f(a, b) = 1 + 2a + 3b + 4ab on a 5 x 4 grid over [0,2] x [-1,1]: bilinear interpolation
    // reproduces it exactly inside, and clamps outside.
    auto f = [](double a, double b) { return 1 + 2 * a + 3 * b + 4 * a * b; };
    const int na = 5, nb = 4;
    std::vector<double> data;
    for (int j = 0; j < nb; ++j) {
        for (int i = 0; i < na; ++i) {
            const double a = 2.0 * i / (na - 1), b = -1.0 + 2.0 * j / (nb - 1);
            data.push_back(f(a, b));
            data.push_back(-f(a, b));
        }
    }
    const Table t = Table::make2D({Measure::K1, 0, 2}, {Measure::K2, -1, 1}, na, nb, 2, data);
    double out[2];
    for (double a : {0.0, 0.13, 0.5, 1.37, 2.0}) {
        for (double b : {-1.0, -0.2, 0.31, 1.0}) {
            t.lookup(a, b, out);
            EXPECT_NEAR(out[0], f(a, b), 1e-12);
            EXPECT_NEAR(out[1], -f(a, b), 1e-12);
        }
    }
    t.lookup(3.0, -7.0, out);
    EXPECT_NEAR(out[0], f(2.0, -1.0), 1e-12);
    // Lookup by measures reads the named axes.
    MeasureValues m;
    m[Measure::K1] = 0.5;
    m[Measure::K2] = 0.25;
    t.lookup(m, out);
    EXPECT_NEAR(out[0], f(0.5, 0.25), 1e-12);
}

TEST(Table, BadTablesThrow) {
    EXPECT_THROW(Table::make1D({Measure::K1, 1.0, -1.0}, 2, 1, {0, 1}), ConfigError);
    EXPECT_THROW(Table::make1D({Measure::K1, -1.0, 1.0}, 3, 1, {0, 1}), ConfigError);
    EXPECT_THROW(Table::make1D({Measure::Normal, -1.0, 1.0}, 2, 1, {0, 1}), ConfigError);
}

// nonPositiveOver: exactly the value ranges whose lookups stay <= 0 (checked by lookups).
TEST(Table, NonPositiveOverMatchesLookups) {
    // nodes at 0, 0.1, ..., 1.0; positive only at 0.5 and 0.6
    std::vector<double> d(11, 0.0);
    d[5] = 0.3;
    d[6] = 0.7;
    d[9] = -0.2;  // negative nodes count as zero opacity
    const Table t = Table::make1D({Measure::Value, 0.0, 1.0}, 11, 1, d);
    EXPECT_TRUE(t.nonPositiveOver(0, 0.0, 0.39));
    EXPECT_FALSE(t.nonPositiveOver(0, 0.0, 0.41));  // the cell [0.4, 0.5] rises to node 0.5
    EXPECT_TRUE(t.nonPositiveOver(0, 0.7, 5.0));     // clamped beyond the last node
    EXPECT_FALSE(t.nonPositiveOver(0, 0.69, 0.9));
    EXPECT_TRUE(t.nonPositiveOver(0, -3.0, -1.0));   // clamped to the first node
    EXPECT_FALSE(t.nonPositiveOver(0, 0.55, 0.55));
    EXPECT_FALSE(t.nonPositiveOver(0, std::nan(""), 0.1));
    EXPECT_FALSE(t.nonPositiveOver(1, 0.0, 0.1));    // a 1D table has no second axis
    // brute force: every range of a fine grid agrees with dense lookups over it
    for (int a = 0; a <= 40; ++a) {
        for (int b = a; b <= 40; ++b) {
            const double lo = -0.1 + 1.2 * a / 40, hi = -0.1 + 1.2 * b / 40;
            bool allZero = true;
            for (int k = 0; k <= 200; ++k) {
                double v;
                t.lookup(lo + (hi - lo) * k / 200, 0, &v);
                allZero &= v <= 0.0;
            }
            if (t.nonPositiveOver(0, lo, hi)) {
                EXPECT_TRUE(allZero) << lo << " " << hi;
            }
        }
    }
    // 2D: zero along the value axis for every u, or not
    std::vector<double> d2(3 * 2, 0.0);
    d2[1 * 3 + 2] = 1.0;  // node (value 1.0, u 1)
    const Table t2 = Table::make2D({Measure::K1, -1, 1}, {Measure::Value, 0, 1}, 3, 2, 1, d2);
    EXPECT_FALSE(t2.nonPositiveOver(0, -1.0, 1.0));  // axis 0 (k1): some u has opacity
    EXPECT_TRUE(t2.nonPositiveOver(0, -1.0, -0.5));  // k1 <= 0 is zero for every value
    EXPECT_FALSE(t2.nonPositiveOver(1, 0.0, 0.2));   // the value cell [0, 1] touches node 1
}

TEST(TransferFunction, OpacityZeroOverValuesNeedsAValueTable) {
    TransferFunction tf;
    EXPECT_FALSE(tf.opacityZeroOverValues(0.0, 1.0));  // no opacity: opaque everywhere
    Stage levoy;
    levoy.kind = Stage::Kind::LevoyOpacity;
    levoy.iso = 0.5;
    tf.addOpacity(levoy);
    EXPECT_FALSE(tf.opacityZeroOverValues(5.0, 6.0));  // Levoy depends on |g|: undecided
    Stage table;
    table.kind = Stage::Kind::OpacityTable;
    table.table = Table::make1D({Measure::Value, 0.0, 1.0}, 3, 1, {0.0, 0.5, 0.0});
    tf.addOpacity(table);
    EXPECT_FALSE(tf.opacityZeroOverValues(0.2, 0.3));
    EXPECT_TRUE(tf.opacityZeroOverValues(1.0, 2.0));  // the table is 0 there: product is 0
}

TEST(Colormap, DivergingIsMagentaNegativeWhiteZeroGreenPositive) {
    const Table t = colormapTable("diverging", Measure::Mean, -1.0, 1.0);
    double neg[3], zero[3], pos[3];
    t.lookup(-1.0, 0, neg);
    t.lookup(0.0, 0, zero);
    t.lookup(1.0, 0, pos);
    EXPECT_GT(neg[0], neg[1]);  // magenta: red and blue above green
    EXPECT_GT(neg[2], neg[1]);
    EXPECT_GT(pos[1], pos[0]);  // green
    EXPECT_GT(pos[1], pos[2]);
    for (double c : zero) EXPECT_NEAR(c, 1.0, 0.01);
    EXPECT_THROW(colormapTable("rainbow", Measure::Mean, 0, 1), ConfigError);
}

TEST(ThicknessContour, Equation5) {
    const double T = 2.0;
    // kv >= 1/T: everything is contour.
    EXPECT_EQ(thicknessContour(0.5, 1.0, T), 1.0);
    EXPECT_EQ(thicknessContour(5.0, 0.99, T), 1.0);
    // kv = 1/(2T): threshold sqrt(0.5 * 1.5).
    const double c = std::sqrt(0.75);
    EXPECT_EQ(thicknessContour(0.25, c - 1e-9, T), 1.0);
    EXPECT_EQ(thicknessContour(0.25, -(c - 1e-9), T), 1.0);
    EXPECT_EQ(thicknessContour(0.25, c + 1e-9, T), 0.0);
    // Concave along the view: no contour except exactly at the silhouette.
    EXPECT_EQ(thicknessContour(-1.0, 0.01, T), 0.0);
}

TEST(TransferFunction, OpacityCorrectionMatchesTheStepRatio) {
    TransferFunction tf;
    Stage s;
    s.kind = Stage::Kind::OpacityTable;
    s.table = Table::make1D({Measure::Value, 0, 1}, 2, 1, {0.3, 0.3});
    tf.addOpacity(s);
    MeasureValues m;
    tf.prepare(1.0, 0.25, 1.0);
    const double a = tf.correctedOpacity(m);
    EXPECT_NEAR(a, 1 - std::pow(0.7, 0.25), 1e-15);
    // Four quarter steps give the same transmittance as one reference step.
    EXPECT_NEAR(std::pow(1 - a, 4), 0.7, 1e-14);
}

TEST(TransferFunction, JsonRoundTripGivesTheSameColoursAndMeasures) {
    const std::string text = R"({
      "color": [
        {"colormap": "diverging", "measure": "mean", "range": [-0.5, 0.5]},
        {"iso-contours": {"measure": "k1", "spacing": 0.2, "width": 0.02}},
        {"thickness-contours": {"thickness-voxels": 1.5}},
        {"ridge-valley": {"scale": 0.3}},
        {"table": {"axes": [{"measure": "gauss", "range": [-1, 1]}], "size": [2], "channels": 3,
                   "data": [1, 0.5, 0.5, 0.5, 0.5, 1]}}
      ],
      "opacity": [{"levoy": {"iso": 0.0, "width-voxels": 2, "alpha": 0.8}}]
    })";
    TransferFunction a = TransferFunction::fromJson(text);
    TransferFunction b = TransferFunction::fromJson(a.toJson());
    ASSERT_EQ(a.colorStages().size(), 5u);
    ASSERT_EQ(b.colorStages().size(), 5u);
    ASSERT_EQ(b.opacityStages().size(), 1u);
    EXPECT_EQ(a.measures().closedBits(), b.measures().closedBits());
    for (Measure m : {Measure::Mean, Measure::K1, Measure::K2, Measure::View, Measure::NdotV,
                      Measure::Gauss, Measure::Value, Measure::GradMag}) {
        EXPECT_TRUE(a.measures().contains(m)) << curvature::name(m);
    }
    a.prepare(0.1, 0.05, 0.1);
    b.prepare(0.1, 0.05, 0.1);
    MeasureValues m;
    for (double x : {-0.7, -0.2, 0.0, 0.13, 0.4}) {
        m[Measure::Mean] = x;
        m[Measure::K1] = x + 0.1;
        m[Measure::K2] = x - 0.2;
        m[Measure::Gauss] = x * 2;
        m[Measure::View] = x + 0.3;
        m[Measure::NdotV] = 0.5 + x / 2;
        m[Measure::Value] = x / 10;
        m[Measure::GradMag] = 1.0;
        EXPECT_LT((a.color(m) - b.color(m)).norm(), 1e-12);
        EXPECT_NEAR(a.opacity(m), b.opacity(m), 1e-15);
    }
    // Levoy ramp: at value 0.1 = half the width (2 voxels x 0.1 x |g|) away: 0.8 x 0.5.
    m[Measure::Value] = 0.1;
    EXPECT_NEAR(a.opacity(m), 0.4, 1e-12);
}

TEST(TransferFunction, BadJsonNamesTheProblem) {
    EXPECT_THROW(TransferFunction::fromJson("{"), ConfigError);
    EXPECT_THROW(TransferFunction::fromJson(R"({"color": [{"colormap": "diverging",
        "measure": "nosuch", "range": [0, 1]}]})"), ConfigError);
    EXPECT_THROW(TransferFunction::fromJson(R"({"color": [{"sparkle": 1}]})"), ConfigError);
    EXPECT_THROW(TransferFunction::preset("nosuch", 1.0), ConfigError);
    for (const std::string& p : TransferFunction::presetNames()) {
        EXPECT_NO_THROW(TransferFunction::preset(p, 0.5).measures()) << p;
    }
}

}  // namespace
}  // namespace curvflow::render
