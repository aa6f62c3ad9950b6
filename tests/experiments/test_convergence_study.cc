// SPDX-License-Identifier: Apache-2.0
/// @file tests/experiments/test_convergence_study.cc
/// @brief `curvflow experiment convergence`, curvature part, end to end at a tiny size: a
/// two-level convergence check with an order assertion from the kernel's promise, the plan,
/// and a sharded run + collect equal to a single run in every non-timing cell.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>
#include <string>

#include "curvature/kernel.h"
#include "experiments/common/sweep.h"
#include "tests/support/process.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using namespace curvflow;
using curvflow::experiments::CsvTable;
using curvflow::experiments::readCsv;
using curvflow::test::runCurvflow;

using curvflow::test::TempDir;

namespace {

/// Row of `t` whose columns `keys` hold `values`; -1 if none.
int findRow(const CsvTable& t, const std::vector<std::pair<std::string, std::string>>& keys) {
    for (std::size_t r = 0; r < t.rows.size(); ++r) {
        bool all = true;
        for (const auto& [c, v] : keys) all = all && t.text(r, c) == v;
        if (all) return static_cast<int>(r);
    }
    return -1;
}

const char* kTiny = "--parts curvature --h0 0.1 --levels 2";

}  // namespace

// bspline3's d1 and d2 filters are both 2-EF (the kernel tables say so; the finisher reports
// it), so its curvature error should fall as h^2 on a smooth surface: sphere of radius 0.5,
// h = 0.1 -> 0.05 (5 and 10 voxels per radius). Bound 1.7 leaves room for the h^3 term.
TEST(ConvergenceStudy, BsplineCurvatureConvergesAtSecondOrderOnTheSphere) {
    TempDir dir("cf-convergence-order");
    const fs::path out = dir.path / "run";
    const auto r = runCurvflow(std::string("--quiet experiment convergence ") + kTiny +
                               " --points 120 --fields sphere,torus --filters bspline3 --out " + out.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const CsvTable curv = readCsv(out / "curvature.csv");
    EXPECT_EQ(curv.rows.size(), 2u * 2u * 5u);  // fields x levels x measures
    const CsvTable orders = readCsv(out / "orders.csv");
    for (const char* m : {"k1", "k2", "mean", "gauss"}) {
        const int row = findRow(orders, {{"field", "sphere"}, {"filters", "bspline3"}, {"measure", m}});
        ASSERT_GE(row, 0) << m;
        EXPECT_EQ(orders.number(row, "promised_order"), 2.0) << m;
        EXPECT_EQ(orders.number(row, "d2_kef"), 2.0) << m;
        EXPECT_GE(orders.number(row, "order_rms"), 1.7) << m;
        EXPECT_LT(orders.number(row, "order_rms"), 3.0) << m;  // not a fluke of cancellation
        EXPECT_LT(orders.number(row, "rms_fine"), orders.number(row, "rms_coarse")) << m;
    }
    // absolute size: 1/r = 2; at h = r/10 the mean curvature is within a few percent
    const int fine = findRow(curv, {{"field", "sphere"}, {"measure", "mean"}, {"level", "1"}});
    ASSERT_GE(fine, 0);
    EXPECT_LT(curv.number(fine, "rms_error"), 0.1);
    EXPECT_NEAR(curv.number(fine, "exact_rms"), 2.0, 1e-9);  // the reference is 1/r
    EXPECT_EQ(curv.number(fine, "points"), 120.0);
    // the sphere's flowlines are straight: the reference is 0 and no relative error exists
    const int flow = findRow(curv, {{"field", "sphere"}, {"measure", "flowline"}, {"level", "1"}});
    ASSERT_GE(flow, 0);
    EXPECT_LT(curv.number(flow, "exact_rms"), 1e-12);
    EXPECT_TRUE(std::isnan(curv.number(flow, "rel_rms_error")));
    // torus: a mean-curvature order of at least 1.7 too
    const int torus = findRow(orders, {{"field", "torus"}, {"filters", "bspline3"}, {"measure", "mean"}});
    ASSERT_GE(torus, 0);
    EXPECT_GE(orders.number(torus, "order_rms"), 1.7);
    EXPECT_TRUE(fs::exists(out / "report.md"));
}

TEST(ConvergenceStudy, PlanListsEveryTaskAndWritesNothing) {
    TempDir dir("cf-convergence-plan");
    const fs::path out = dir.path / "plan";
    const auto r = runCurvflow(std::string("--quiet experiment convergence ") + kTiny +
                               " --fields sphere,ml --plan --out " + out.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    EXPECT_FALSE(fs::exists(out));
    const std::size_t sets = curvature::namedFilterSets().size();
    std::istringstream in(r.out);
    std::string line;
    std::size_t tasks = 0;
    std::set<std::string> labels;
    while (std::getline(in, line)) {
        if (line.empty() || line[0] == '#') continue;
        ++tasks;
        labels.insert(line.substr(0, line.find('\t', line.find('\t') + 1)));
        EXPECT_NE(line.find("\"kind\":\"curvature\""), std::string::npos) << line;
    }
    EXPECT_EQ(tasks, 2u * 2u * sets);  // fields x levels x every named set
    EXPECT_EQ(labels.size(), tasks);
    EXPECT_NE(r.out.find("marschner-lobb h=0.02 bspline3"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("sphere h=0.05 moller8"), std::string::npos) << r.out;
}

TEST(ConvergenceStudy, ShardedRunEqualsSingleRunInEveryNonTimingCell) {
    TempDir dir("cf-convergence-shards");
    const std::string common = std::string("--quiet experiment convergence ") + kTiny +
                               " --points 40 --fields torus,ellipsoid --filters "
                               "catmull-rom,ctmr-bspline3";
    const fs::path single = dir.path / "single", s0 = dir.path / "s0", s1 = dir.path / "s1",
                   merged = dir.path / "merged";
    ASSERT_EQ(runCurvflow(common + " --out " + single.string()).exitCode, 0);
    auto a = runCurvflow(common + " --task-index 0 --task-count 2 --out " + s0.string());
    ASSERT_EQ(a.exitCode, 0) << a.err;
    auto b = runCurvflow(common + " --task-index 1 --task-count 2 --out " + s1.string());
    ASSERT_EQ(b.exitCode, 0) << b.err;
    auto c = runCurvflow("--quiet experiment collect " + s0.string() + " " + s1.string() +
                         " --out " + merged.string());
    ASSERT_EQ(c.exitCode, 0) << c.err;

    for (const char* name : {"curvature.csv", "orders.csv"}) {
        const CsvTable x = readCsv(single / name), y = readCsv(merged / name);
        ASSERT_EQ(x.columns, y.columns) << name;
        ASSERT_EQ(x.rows.size(), y.rows.size()) << name;
        ASSERT_GT(x.rows.size(), 0u) << name;
        for (std::size_t r = 0; r < x.rows.size(); ++r)
            for (std::size_t k = 0; k < x.columns.size(); ++k) {
                if (x.columns[k] == "ns_per_probe") continue;  // the only timing column
                EXPECT_EQ(x.rows[r][k], y.rows[r][k]) << name << " row " << r << " column "
                                                      << x.columns[k];
            }
    }
    EXPECT_TRUE(fs::exists(merged / "report.md"));
}

TEST(ConvergenceStudy, BadOptionsAreOneLineErrors) {
    TempDir dir("cf-convergence-bad");
    for (const std::string& bad : {std::string("--fields cube"), std::string("--levels 1"),
                                   std::string("--parts shading"),
                                   std::string("--filters nosuchset")}) {
        const auto r = runCurvflow(std::string("--quiet experiment convergence ") + bad +
                                   " --out " + (dir.path / "x").string());
        EXPECT_EQ(r.exitCode, 1) << bad << ": " << r.err;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        EXPECT_NE(r.err.find(bad.substr(0, bad.find(' '))), std::string::npos) << r.err;
        EXPECT_FALSE(fs::exists(dir.path / "x"));
    }
}
