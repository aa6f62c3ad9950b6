// SPDX-License-Identifier: Apache-2.0
/// @file tests/experiments/test_commands.cc
/// @brief `curvflow smooth` and `curvflow render` end to end. smooth: outputs of a normal run, and a run past the
/// fourth-order flow's stability bound, which is a result (status diverged, exit 2, every
/// output still written), not a crash.
#include <gtest/gtest.h>
#include <openvdb/openvdb.h>
#include <openvdb/io/File.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <utility>
#include <nlohmann/json.hpp>

#include "curvature/util/atomic_file.h"
#include "render/image_io.h"
#include "tests/support/process.h"

namespace fs = std::filesystem;
using curvflow::readFile;
using curvflow::test::runCurvflow;

namespace {
fs::path freshDir(const std::string& name) {
    const fs::path p = fs::temp_directory_path() / (name + "-" + std::to_string(::getpid()));
    fs::remove_all(p);
    return p;
}
std::size_t lines(const fs::path& f) {
    std::ifstream in(f);
    std::string l;
    std::size_t n = 0;
    while (std::getline(in, l)) n += !l.empty();
    return n;
}
}  // namespace

TEST(SmoothCommand, SphereRunWritesLevelSetStatsAndManifest) {
    const fs::path out = freshDir("curvflow-smooth");
    const auto r = runCurvflow("--quiet smooth --scene sphere,voxels=20 --method mcf --iterations 3 "
                               "--save-every 1 --out " + out.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    EXPECT_EQ(lines(out / "stats.csv"), 1u + 4u);  // header, the input, 3 iterations
    ASSERT_TRUE(fs::exists(out / "final.vdb"));
    openvdb::initialize();
    openvdb::io::File file((out / "final.vdb").string());
    file.open();
    auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid("surface"));
    file.close();
    ASSERT_TRUE(grid);
    EXPECT_EQ(grid->getGridClass(), openvdb::GRID_LEVEL_SET);
    // mean-curvature flow shrinks the sphere: the centre stays inside (negative)
    EXPECT_LT(grid->tree().getValue(openvdb::Coord(0, 0, 0)), 0.0f);
    for (int i = 1; i <= 3; ++i) {
        char name[32];
        std::snprintf(name, sizeof name, "snapshots/%04d.vdb", i);
        EXPECT_TRUE(fs::exists(out / name)) << name;
    }
    const auto m = nlohmann::json::parse(readFile(out / "manifest.json"));
    EXPECT_EQ(m["parameters"]["method"], "mcf");
    EXPECT_EQ(m["parameters"]["dt-factor"], "0.9");  // a default, recorded
    fs::remove_all(out);
}

TEST(SmoothCommand, FourthOrderPastItsBoundDivergesAsAResult) {
    const fs::path out = freshDir("curvflow-smooth-diverge");
    const auto r = runCurvflow("--quiet smooth --scene sphere,voxels=20,noise=0.3 --method fourth "
                               "--dt-factor 4 --iterations 40 --out " + out.string());
    EXPECT_EQ(r.exitCode, 2) << r.err;
    ASSERT_TRUE(fs::exists(out / "manifest.json"));
    const auto m = nlohmann::json::parse(readFile(out / "manifest.json"));
    EXPECT_EQ(m["status"], "diverged") << m.dump();
    EXPECT_TRUE(fs::exists(out / "stats.csv"));
    fs::remove_all(out);
}

TEST(SmoothCommand, RenormSchemeAndNormalCadenceAreRecordedAndBadOnesAreOneLine) {
    const fs::path out = freshDir("curvflow-smooth-scheme");
    auto r = runCurvflow("--quiet smooth --scene sphere,voxels=20,noise=0.3 --method iso "
                         "--renorm-scheme second --normal-every 2 --iterations 4 --out " +
                         out.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const auto m = nlohmann::json::parse(readFile(out / "manifest.json"));
    EXPECT_EQ(m["parameters"]["renorm-scheme"], "second");
    EXPECT_EQ(m["parameters"]["normal-every"], "2");
    fs::remove_all(out);
    // without --renorm-scheme and --normal-every the manifest names the method's defaults
    struct Default {
        std::string method, scheme, normalEvery;
    };
    for (const Default& d : {Default{"iso", "second", "4"}, Default{"aniso", "hjweno5", "1"}}) {
        r = runCurvflow("--quiet smooth --scene sphere,voxels=20 --method " + d.method +
                        " --iterations 1 --out " + out.string());
        ASSERT_EQ(r.exitCode, 0) << r.err;
        const auto p = nlohmann::json::parse(readFile(out / "manifest.json"))["parameters"];
        EXPECT_EQ(p["renorm-scheme"], d.scheme) << d.method;
        EXPECT_EQ(p["normal-every"], d.normalEvery) << d.method;
        fs::remove_all(out);
    }
    // {bad option, what its one error line names}
    using Bad = std::pair<std::string, std::string>;
    for (const auto& [bad, named] : {Bad{"--method aniso --normal-every 0", "normal-every"},
                                     Bad{"--renorm-scheme weno3", "weno3"}}) {
        r = runCurvflow("--quiet smooth --scene sphere,voxels=20 " + bad +
                        " --iterations 2 --out " + out.string());
        EXPECT_EQ(r.exitCode, 1) << bad;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        EXPECT_NE(r.err.find(named), std::string::npos) << r.err;
        EXPECT_FALSE(fs::exists(out)) << bad;
    }
}

// `curvflow bench smooth --no-itk` on small scenes (its ITK race is tested in tests/itk): every
// speed-against-accuracy study is in the manifest, one entry per run, and the in-place
// renormalisation race has a time for both sides of every scheme. (Times are not asserted:
// speed is measured by the benchmark itself, docs/benchmarks.md.)
TEST(BenchSmoothCommand, WithoutItkRecordsEveryStudy) {
    const fs::path out = freshDir("curvflow-bench-smooth");
    const auto r = runCurvflow("--threads 1 --quiet bench smooth --no-itk --iterations 3 "
                               "--voxels 24 --sphere-voxels 24 --out " + out.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const auto m = nlohmann::json::parse(readFile(out / "manifest.json"))["results"];
    EXPECT_FALSE(m["itk_available"].get<bool>());
    // 2 scenes x 2 methods x 2 run lengths, times 4 renorm cadences and 4 normal cadences
    EXPECT_EQ(m["renorm_cadence"].size(), 32u);
    EXPECT_EQ(m["normal_every"].size(), 32u);
    for (const auto& e : m["normal_every"]) {
        EXPECT_GT(e["rms_error_voxels"].get<double>(), 0.0);
        EXPECT_LT(e["rms_error_voxels"].get<double>(), 0.5);  // below the noise amplitude
    }
    ASSERT_EQ(m["renorm_in_place"].size(), 3u);
    for (const auto& e : m["renorm_in_place"]) {
        EXPECT_GT(e["tracker_ms"].get<double>(), 0.0);
        EXPECT_GT(e["ours_ms"].get<double>(), 0.0);
        EXPECT_GT(e["band_voxels"].get<double>(), 1000.0);
    }
    fs::remove_all(out);
}

// `curvflow bench probe` on a few points: a row per volume, order and thread count, Teem timed
// on the list --teem-passes times over (its points file holds that many copies). (Times are
// not asserted, as above: with so few points Teem's net time is within its start-up noise.)
TEST(BenchProbeCommand, TimesTeemOverRepeatedPasses) {
    ASSERT_EQ(curvflow::test::runCommand("command -v teem-gprobe").exitCode, 0)
        << "teem-gprobe is missing: install Debian teem-apps (scripts/install-deps)";
    const fs::path out = freshDir("curvflow-bench-probe");
    const auto r = runCurvflow("--quiet bench probe --points 3000 --repeats 1 --sets bspline3 "
                               "--teem-passes 3 --out " + out.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const std::string csv = readFile(out / "results.csv");
    EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 1 + 6 * 2 * 2) << csv;  // header + rows
    const auto m = nlohmann::json::parse(readFile(out / "manifest.json"))["results"];
    EXPECT_EQ(m["teem_passes"].get<int>(), 3);
    ASSERT_EQ(m["rows"].size(), 6u);
    for (const auto& row : m["rows"]) {
        EXPECT_EQ(row["teem_kernels"], "bspln3/bspln3d/bspln3dd") << row;
        EXPECT_TRUE(row["teem_ns_per_probe"].is_number()) << row;  // timed, whatever its value
    }
    // the points file: 3 x 9000 raw doubles, the same 3000 points three times over
    const std::string pts = readFile(out / "ml41-points.nrrd");
    ASSERT_NE(pts.find("sizes: 3 9000\n"), std::string::npos) << pts.substr(0, 200);
    const std::size_t data = pts.find("\n\n");
    ASSERT_NE(data, std::string::npos);
    const std::size_t pass = 3 * 3000 * sizeof(double);
    ASSERT_EQ(pts.size() - (data + 2), 3 * pass);
    const std::string first = pts.substr(data + 2, pass);
    EXPECT_EQ(pts.substr(data + 2 + pass, pass), first);
    EXPECT_EQ(pts.substr(data + 2 + 2 * pass, pass), first);
    fs::remove_all(out);
}

TEST(SmoothCommand, ExactlyOneSourceIsRequired) {
    const auto r = runCurvflow("--quiet smooth --iterations 2 --out /tmp/never-written");
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(fs::exists("/tmp/never-written"));
}

// `curvflow render` end to end (its library is tested in tests/render): a sphere scene of
// radius 1 rendered in surface mode; every hit pixel's total-curvature AOV is sqrt(2)/r.
TEST(RenderCommand, SphereSurfaceFrameHasTheAnalyticTotalCurvature) {
    const fs::path out = freshDir("curvflow-render");
    fs::create_directories(out);
    const auto r = runCurvflow("--quiet render --input scene:sphere,voxels=32 --mode surface "
                               "--filters bspline3 --inside lower --size 40x40 --eye 0,0,5 "
                               "--target 0,0,0 --aov total,depth --out " + (out / "f.exr").string() +
                               " --png " + (out / "f.png").string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    EXPECT_TRUE(fs::exists(out / "f.png"));
    EXPECT_TRUE(fs::exists(out / "manifest.json"));
    const auto img = curvflow::render::readExr(out / "f.exr");
    ASSERT_TRUE(img.hasChannel("total"));
    const auto& a = img.channel("A");
    const auto& total = img.channel("total");
    int hits = 0;
    for (std::size_t i = 0; i < a.size(); ++i) {
        if (a[i] < 1.0f) continue;
        ++hits;
        EXPECT_NEAR(total[i], std::sqrt(2.0), 0.05) << "pixel " << i;
    }
    EXPECT_GT(hits, 100);
    fs::remove_all(out);
}

// Two renders into one folder: each keeps its own <stem>.manifest.json naming its outputs;
// manifest.json is the latest one's.
TEST(RenderCommand, RendersSharingAFolderKeepTheirOwnManifests) {
    const fs::path out = freshDir("curvflow-render-two");
    fs::create_directories(out);
    for (const char* name : {"a", "b"}) {
        const auto r = runCurvflow("--quiet render --input scene:sphere,voxels=16 --size 24x24 "
                                   "--preset total --out " + (out / (std::string(name) + ".exr")).string());
        ASSERT_EQ(r.exitCode, 0) << r.err;
    }
    auto outputsOf = [&](const fs::path& m) {
        std::ifstream in(m);
        const nlohmann::json j = nlohmann::json::parse(in);
        return j["outputs"].dump();
    };
    ASSERT_TRUE(fs::exists(out / "a.manifest.json"));
    ASSERT_TRUE(fs::exists(out / "b.manifest.json"));
    EXPECT_NE(outputsOf(out / "a.manifest.json").find("a.exr"), std::string::npos);
    EXPECT_EQ(outputsOf(out / "a.manifest.json").find("b.exr"), std::string::npos);
    EXPECT_NE(outputsOf(out / "b.manifest.json").find("b.exr"), std::string::npos);
    EXPECT_NE(outputsOf(out / "manifest.json").find("b.exr"), std::string::npos);
    fs::remove_all(out);
}
