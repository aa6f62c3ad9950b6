// SPDX-License-Identifier: Apache-2.0
// `curvflow experiment filters` end to end (tiny: Marschner–Lobb 41^3, 32x32 images, a handful
// of sets): orderings with an analytic reason, a named set equal to its designed triple, every
// pixel hit (the ML 0.5 isosurface is a height field), --plan, sharded + collect = one run, and
// the error for a bad resolution.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <string>

#include "experiments/common/sweep.h"
#include "tests/support/process.h"

namespace fs = std::filesystem;
using namespace curvflow;
using namespace curvflow::experiments;
using curvflow::test::runCurvflow;

namespace {

fs::path freshDir(const std::string& name) {
    const fs::path d = fs::temp_directory_path() / ("curvflow_filters_" + name);
    fs::remove_all(d);
    return d;
}

// catmull-rom and ctmr-bspline3 (Fig. 3(a), (d)); ctmr-bspline3 again as designed triple
// (Catmull–Rom is the only interpolating C1 3-EF cubic, bspline3:d1 = 1-D C1 2-EF,
// bspline3:d2 = the only 2-EF 4-sample 2-D filter); the same value/d1 with a 1-EF C3 second
// derivative (a reference row; which of the two wins depends on the image size, so no
// ordering is asserted for it).
const std::string kTasks =
    " --sets catmull-rom ctmr-bspline3 --triples 0,1,3/1,1,2/2,0,2 0,1,3/1,1,2/2,3,1";
const std::string kSmall = " --resolution 41 --size 32x32 --probe-points 500 --repeats 1";

std::map<std::string, std::size_t> byLabel(const CsvTable& t) {
    std::map<std::string, std::size_t> m;
    for (std::size_t i = 0; i < t.rows.size(); ++i) m[t.text(i, "label")] = i;
    return m;
}

}  // namespace

TEST(FiltersStudy, KnownOrderingsAndIdentities) {
    const fs::path out = freshDir("order");
    const auto r = runCurvflow("--quiet experiment filters" + kSmall + kTasks + " --out " + out.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const CsvTable t = readCsv(out / "filters.csv");
    ASSERT_EQ(t.rows.size(), 4u);
    auto row = byLabel(t);
    const std::size_t cr = row.at("catmull-rom"), cb = row.at("ctmr-bspline3"),
                      cbd = row.at("0,1,3/1,1,2/2,0,2"), c3 = row.at("0,1,3/1,1,2/2,3,1");
    for (std::size_t i = 0; i < t.rows.size(); ++i) {
        // orthographic from +z over [-1,1]^2: the 0.5 isosurface z(x, y) is hit by every ray
        EXPECT_EQ(t.number(i, "hits"), 32 * 32) << t.text(i, "label");
        EXPECT_EQ(t.number(i, "pixels"), 32 * 32);
        EXPECT_GT(t.number(i, "rms_error"), 0.0);
        EXPECT_GE(t.number(i, "max_error"), t.number(i, "rms_error"));
        EXPECT_GT(t.number(i, "ns_per_probe"), 0.0);
        EXPECT_EQ(t.number(i, "support"), 4);
        EXPECT_TRUE(fs::exists(out / t.text(i, "image"))) << t.text(i, "image");
    }
    // B-spline derivatives beat Catmull–Rom's own (paper Sec. 4): the same value filter, and
    // ctmr:d2 is a discontinuous 1-EF filter where bspline3:d2 is continuous and 2-EF
    EXPECT_LT(t.number(cb, "rms_error"), t.number(cr, "rms_error"));
    EXPECT_EQ(t.text(cr, "d2_A"), "1");
    EXPECT_EQ(t.text(cr, "d2_C"), "n");
    EXPECT_EQ(t.text(cb, "d2_A"), "2");
    EXPECT_EQ(t.text(cb, "d2_C"), "0");
    // the named set is the designed triple (the solver's unique filters): same kernels, so the
    // same image up to rounding of differently written tables
    EXPECT_NEAR(t.number(cbd, "rms_error"), t.number(cb, "rms_error"), 1e-6 * t.number(cb, "rms_error"));
    EXPECT_EQ(t.text(cb, "value_requests"), t.text(cbd, "value_requests"));
    EXPECT_NE(t.text(cb, "value_requests").find("0,1,3"), std::string::npos);
    EXPECT_NE(t.text(cb, "d2_requests").find("2,0,2"), std::string::npos);
    // a different second derivative changes the image (C3 1-EF, degree 7, vs C0 2-EF)
    EXPECT_EQ(t.text(c3, "d2_C"), "3");
    EXPECT_EQ(t.text(c3, "d2_A"), "1");
    EXPECT_NE(t.number(c3, "rms_error"), t.number(cbd, "rms_error"));
    // the finisher's outputs
    for (const char* f : {"report.md", "ranking.csv", "montage.png", "montage-named.png", "sweep.json"})
        EXPECT_TRUE(fs::exists(out / f)) << f;
}

TEST(FiltersStudy, PlanListsEveryTaskAndWritesNothing) {
    const fs::path out = freshDir("plan");
    const auto r = runCurvflow("experiment filters --plan --out " + out.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    // 10 interpolating value x 5 first- x 4 second-derivative kernels after merging the
    // requests that give the same kernel (the paper's 200), plus the 7 named sets
    EXPECT_NE(r.out.find(": 207 tasks"), std::string::npos) << r.out.substr(0, 400);
    for (const char* s : {"\tmoller4\t", "\tctmr-bspline3\t", "\t0,3,3/1,2,2/2,0,2\t",
                          "\t0,0,2/1,0,2/2,0,2\t"})
        EXPECT_NE(r.out.find(s), std::string::npos) << s;
    EXPECT_FALSE(fs::exists(out));
    const auto ni = runCurvflow("experiment filters --plan --non-interpolating --no-named --out " +
                                out.string());
    ASSERT_EQ(ni.exitCode, 0) << ni.err;
    // + 5 non-interpolating value filters no interpolating one equals (bspline3 among them)
    EXPECT_NE(ni.out.find(": 300 tasks"), std::string::npos) << ni.out.substr(0, 400);
    EXPECT_NE(ni.out.find("\tn,2,2/1,1,2/2,0,2\t"), std::string::npos);
}

TEST(FiltersStudy, ShardedAndCollectedEqualsOneRun) {
    const fs::path one = freshDir("one"), a = freshDir("a"), b = freshDir("b"), c = freshDir("c");
    const std::string args = "--quiet experiment filters" + kSmall + kTasks;
    ASSERT_EQ(runCurvflow(args + " --out " + one.string()).exitCode, 0);
    ASSERT_EQ(runCurvflow(args + " --task-index 0 --task-count 2 --out " + a.string()).exitCode, 0);
    ASSERT_EQ(runCurvflow(args + " --task-index 1 --task-count 2 --out " + b.string()).exitCode, 0);
    const auto r = runCurvflow("--quiet experiment collect " + a.string() + " " + b.string() +
                               " --out " + c.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const CsvTable t1 = readCsv(one / "filters.csv"), t2 = readCsv(c / "filters.csv");
    ASSERT_EQ(t1.columns, t2.columns);
    ASSERT_EQ(t1.rows.size(), t2.rows.size());
    for (std::size_t i = 0; i < t1.rows.size(); ++i) {
        for (const std::string& col : t1.columns) {
            if (col != "ns_per_probe") {
                EXPECT_EQ(t1.text(i, col), t2.text(i, col)) << i << " " << col;
            }
        }
    }
    EXPECT_TRUE(fs::exists(c / "report.md"));
    EXPECT_TRUE(fs::exists(c / "montage.png"));
}

TEST(FiltersStudy, BadResolutionIsOneLineAndNoOutput) {
    const fs::path out = freshDir("bad");
    const auto r = runCurvflow("experiment filters --resolution 40 --out " + out.string());
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_NE(r.err.find("--resolution"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out / "filters.csv"));
}
