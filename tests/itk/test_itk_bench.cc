// SPDX-License-Identifier: Apache-2.0
/// @file tests/itk/test_itk_bench.cc
/// @brief The ITK race of `curvflow bench smooth` (issue 5): `curvflow-itk-smooth` runs ITK
/// 5.2's fourth-order filters on a NRRD we write, and we read its output back. This binary
/// is registered only when ITK was found and the executable is built (tests/CMakeLists.txt),
/// so a build without ITK has no such test rather than a skipped one.
///
/// Oracles: the true sphere (radius known exactly) and the exact distance to the clean
/// scene (levelset::shapeError); the error must fall, the radius must stay.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <openvdb/openvdb.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdlib>
#include <map>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "curvature/util/atomic_file.h"
#include "curvature/volume_io.h"
#include "experiments/common/voxel_nrrd.h"
#include "levelset/scenes.h"
#include "tests/support/process.h"

namespace fs = std::filesystem;
using curvflow::test::ProcessResult;
using curvflow::test::runCommand;
using curvflow::test::runCurvflow;

namespace {

std::string itkBinary() { return std::string(CURVFLOW_BIN_DIR) + "/curvflow-itk-smooth"; }

class ItkSmooth : public ::testing::Test {
protected:
    void SetUp() override {
        dir = fs::temp_directory_path() /
              ("curvflow-itk-test-" + std::to_string(::getpid()) + "-" +
               ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::remove_all(dir);
        fs::create_directories(dir);
    }
    void TearDown() override { fs::remove_all(dir); }
    fs::path dir;
};

/// Mean distance of the zero crossing from the origin, in voxels.
double meanRadiusVoxels(const openvdb::FloatGrid& phi) {
    const auto pts = curvflow::levelset::zeroCrossingPoints(phi);
    double s = 0;
    for (const auto& p : pts) s += p.length();
    return s / double(pts.size()) / phi.voxelSize()[0];
}

}  // namespace

// ITK's isotropic filter on a noisy sphere of radius 24 voxels: the RMS distance to the true
// sphere falls by more than 3x in 20 iterations, the radius stays within 0.5 voxel (total-
// curvature flow does not shrink a sphere), and the JSON line reports what ran.
TEST_F(ItkSmooth, IsotropicFilterSmoothsNoisySphereAndKeepsItsRadius) {
    const std::string spec = "sphere,voxels=48,noise=0.5,seed=3";
    auto grid = curvflow::levelset::makeScene(spec);
    auto truth = curvflow::levelset::parseSceneSpec(spec);
    truth.noiseVoxels = 0;
    const auto box = curvflow::experiments::itkBox(*grid);
    curvflow::experiments::writeVoxelNrrd(dir / "in.nrrd", *grid, box);
    const double before = curvflow::levelset::shapeError(*grid, truth).rmsVoxels;
    const ProcessResult r = runCommand(itkBinary() + " --input " + (dir / "in.nrrd").string() +
                                       " --output " + (dir / "out.nrrd").string() +
                                       " --filter iso --iterations 20 --threads 1");
    ASSERT_EQ(r.exitCode, 0) << r.err;
    auto out = curvflow::experiments::readVoxelNrrd(dir / "out.nrrd", *grid, box);
    const double after = curvflow::levelset::shapeError(*out, truth).rmsVoxels;
    EXPECT_GT(before, 0.2);
    EXPECT_LT(after, before / 3.0) << "before " << before << " after " << after;
    EXPECT_NEAR(meanRadiusVoxels(*out), 24.0, 0.5);

    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["iterations"].get<int>(), 20);
    EXPECT_EQ(j["threads"].get<int>(), 1);
    EXPECT_EQ(j["normal_process_type"].get<int>(), 0);
    EXPECT_GE(j["normal_process_calls"].get<int>(), 1);
    ASSERT_EQ(j["dt"].size(), 20u);
    ASSERT_EQ(j["cumulative_ms"].size(), 20u);
    double t = 0;
    for (const auto& dt : j["dt"]) {  // ITK's CFL: dt <= 1/(2 * 3) voxel^2
        EXPECT_GT(dt.get<double>(), 0.0);
        EXPECT_LE(dt.get<double>(), 1.0 / 6.0 + 1e-9);
        t += dt.get<double>();
    }
    EXPECT_NEAR(j["simulated_time_voxels2"].get<double>(), t, 1e-6);
    EXPECT_GT(j["active_layer_voxels"].get<double>(), 1000.0);  // ~ the sphere's area in voxels
    EXPECT_GT(j["update_ms"].get<double>(), 0.0);
}

// The anisotropic filter with the conductance bench smooth uses (sqrt(2) x 0.1 - 0.001) on the
// noisy box-and-cylinder: the error against the clean CSG shape falls, and the snapshot of
// the last iteration has the same zero crossing as the output.
TEST_F(ItkSmooth, AnisotropicFilterDenoisesCsgAndSnapshotsMatchTheOutput) {
    const std::string spec = "csg,voxels=40,noise=0.5,seed=2";
    auto grid = curvflow::levelset::makeScene(spec);
    auto truth = curvflow::levelset::parseSceneSpec(spec);
    truth.noiseVoxels = 0;
    const auto box = curvflow::experiments::itkBox(*grid);
    curvflow::experiments::writeVoxelNrrd(dir / "in.nrrd", *grid, box);
    const double before = curvflow::levelset::shapeError(*grid, truth).rmsVoxels;
    const ProcessResult r = runCommand(
        itkBinary() + " --input " + (dir / "in.nrrd").string() + " --output " +
        (dir / "out.nrrd").string() +
        " --filter aniso --conductance 0.1404 --iterations 15 --threads 1 --snapshots 5,15"
        " --snapshot-prefix " + (dir / "s-").string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["normal_process_type"].get<int>(), 1);
    EXPECT_NEAR(j["normal_process_conductance"].get<double>(), 0.1404, 1e-6);
    auto out = curvflow::experiments::readVoxelNrrd(dir / "out.nrrd", *grid, box);
    auto snap = curvflow::experiments::readVoxelNrrd(dir / "s-0015.nrrd", *grid, box);
    ASSERT_TRUE(fs::exists(dir / "s-0005.nrrd"));
    const double after = curvflow::levelset::shapeError(*out, truth).rmsVoxels;
    EXPECT_LT(after, 0.75 * before) << "before " << before << " after " << after;
    EXPECT_NEAR(curvflow::levelset::shapeError(*snap, truth).rmsVoxels, after, 1e-4);
}

// Bad inputs: one line on stderr, exit 1 (usage) or 2 (run), no output file.
TEST_F(ItkSmooth, BadInputsFailWithOneLineAndNoOutput) {
    auto oneLine = [](const ProcessResult& r) {
        return r.err.rfind("curvflow-itk-smooth: error: ", 0) == 0 &&
               r.err.find('\n') == r.err.size() - 1;
    };
    const std::string out = (dir / "out.nrrd").string();
    ProcessResult r = runCommand(itkBinary() + " --input " + (dir / "missing.nrrd").string() +
                                 " --output " + out);
    EXPECT_EQ(r.exitCode, 2);
    EXPECT_TRUE(oneLine(r)) << r.err;
    EXPECT_NE(r.err.find("missing.nrrd"), std::string::npos) << r.err;

    curvflow::curvature::writeNrrdArray(dir / "positive.nrrd", std::vector<double>(8 * 8 * 8, 2.0),
                                        {8, 8, 8});
    r = runCommand(itkBinary() + " --input " + (dir / "positive.nrrd").string() + " --output " + out);
    EXPECT_EQ(r.exitCode, 2);
    EXPECT_TRUE(oneLine(r)) << r.err;
    EXPECT_NE(r.err.find("no zero crossing"), std::string::npos) << r.err;

    r = runCommand(itkBinary() + " --input " + (dir / "positive.nrrd").string() + " --output " +
                   out + " --filter iso --conductance 0.2");
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_TRUE(oneLine(r)) << r.err;
    r = runCommand(itkBinary() + " --input x.nrrd --output " + out + " --iterations 0");
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_TRUE(oneLine(r)) << r.err;
    EXPECT_FALSE(fs::exists(out));
    for (const auto& e : fs::directory_iterator(dir)) {  // no temporary left behind
        EXPECT_EQ(e.path().filename().string().rfind(".tmp", 0), std::string::npos) << e.path();
    }
}

// `curvflow bench smooth` races ITK in the same run: itk-iso / itk-aniso rows for the anchor
// sphere and the three noisy scenes, at our iteration count and at --itk-iterations, with
// the same error metric; on the noisy scenes ITK's least measured error is below the input's
// (iso: by 10 %); itk.csv
// has the equal-error comparison; --no-itk gives no ITK rows and says so in the manifest.
TEST_F(ItkSmooth, BenchSmoothRacesItkInTheSameRun) {
    const std::string common =
        "--threads 1 --quiet bench smooth --voxels 24 --iterations 3 --sphere-voxels 24 "
        "--itk-iterations 8 --out ";
    ProcessResult r = runCurvflow(common + (dir / "with").string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const auto m = nlohmann::json::parse(curvflow::readFile(dir / "with" / "manifest.json"));
    ASSERT_TRUE(m["results"]["itk_available"].get<bool>());
    std::istringstream csv(curvflow::readFile(dir / "with" / "results.csv"));
    std::string line;
    std::getline(csv, line);
    EXPECT_NE(line.find("itk_over_ours_ms"), std::string::npos);
    int itkRows = 0;
    while (std::getline(csv, line)) {
        if (line.find(",itk-") == std::string::npos) continue;
        ++itkRows;
        EXPECT_TRUE(line.find(",itk-iso,") != std::string::npos ||
                    line.find(",itk-aniso,") != std::string::npos) << line;
        EXPECT_NE(line.find(",ok,"), std::string::npos) << line;
    }
    EXPECT_EQ(itkRows, 4 * 2 * 2);  // 4 scenes x {iso, aniso} x {3, 8 iterations}
    const auto& runs = m["results"]["itk_runs"];
    ASSERT_EQ(runs.size(), 8u);
    for (const auto& run : runs) {
        ASSERT_TRUE(run["ok"].get<bool>()) << run.dump();
        const auto& err = run["rms_error_voxels_at_iteration"];
        ASSERT_TRUE(err.contains("0") && err.contains("3") && err.contains("8")) << run.dump();
        if (run["scene"].get<std::string>().find("noise") != std::string::npos) {
            // ITK denoises first (its one big normal-processing step); isotropic flow then
            // rounds the CSG edges, so the error may rise again: the least error is below.
            double least = err["0"].get<double>();
            for (const auto& [k, e] : err.items()) {
                if (k != "0") least = std::min(least, e.get<double>());
            }
            // aniso with the matched conductance 0.14 stops most of ITK's flux on this noise
            // (measured, see docs/benchmarks/itk.md): it still lowers the error, a little.
            const double factor = run["filter"].get<std::string>() == "iso" ? 0.9 : 1.0;
            EXPECT_LT(least, factor * err["0"].get<double>()) << run.dump();
        }
    }
    // each ITK run against our defaults and against ours on ITK's normal schedule (aniso
    // also with second-order ENO renormalisation), all at ITK's dt (dx^2/6): equal simulated
    // time at every iteration
    const auto& equal = m["results"]["itk_equal_error"];
    ASSERT_EQ(equal.size(), 4u * (2u + 3u));
    int schedule = 0, second = 0;
    for (const auto& e : equal) {
        const std::string ours = e["our_method"].get<std::string>();
        EXPECT_EQ(ours.rfind(e["itk_method"].get<std::string>().substr(4), 0), 0u) << e.dump();
        schedule += ours.find("/itk-schedule") != std::string::npos;
        if (ours.find("/itk-schedule+second") != std::string::npos) {
            ++second;
            EXPECT_EQ(ours, "aniso/itk-schedule+second") << e.dump();
        }
    }
    EXPECT_EQ(schedule, 4 * 3);
    EXPECT_EQ(second, 4);
    EXPECT_TRUE(fs::exists(dir / "with" / "itk.csv"));
    // each side of the race is the fastest of --race-repeats (default 3) runs, and itk/*.json
    // holds the line of the run that is reported, not of the last one
    EXPECT_EQ(m["results"]["race_repeats"].get<int>(), 3);
    std::set<double> reported;
    for (const auto& run : runs) reported.insert(run["update_ms"].get<double>());
    int jsons = 0;
    for (const auto& e : fs::directory_iterator(dir / "with" / "itk")) {
        if (e.path().extension() != ".json") continue;
        const auto j = nlohmann::json::parse(curvflow::readFile(e.path()));
        EXPECT_EQ(reported.count(j["update_ms"].get<double>()), 1u) << e.path();
        ++jsons;
    }
    EXPECT_EQ(jsons, 8);
    // race_curves.csv: error against cumulative time for every one of our rows and both ITK
    // filters on every scene, from iteration 0 (time 0, the input's error) on, time never
    // decreasing; ITK's at its snapshot iterations up to --itk-iterations. The chart is made
    // from it wherever Debian's python3 has matplotlib.
    {
        std::istringstream curves(curvflow::readFile(dir / "with" / "race_curves.csv"));
        std::getline(curves, line);
        EXPECT_EQ(line, "scene,method,iteration,ms,rms_error_voxels");
        std::map<std::pair<std::string, std::string>, std::vector<std::array<double, 3>>> series;
        while (std::getline(curves, line)) {
            const std::size_t q = line.rfind('"');  // scene specs hold commas: quoted
            ASSERT_NE(q, std::string::npos) << line;
            std::istringstream rest(line.substr(q + 2));
            std::string method, field;
            std::getline(rest, method, ',');
            std::array<double, 3> v{};
            for (double& x : v) {
                ASSERT_TRUE(std::getline(rest, field, ',')) << line;
                x = std::stod(field);
            }
            series[{line.substr(1, q - 1), method}].push_back(v);
        }
        EXPECT_EQ(series.size(), 4u * (5u + 2u));
        for (const auto& [key, pts] : series) {
            ASSERT_FALSE(pts.empty());
            EXPECT_EQ(pts.front()[0], 0.0) << key.first << " " << key.second;
            EXPECT_EQ(pts.front()[1], 0.0) << key.first << " " << key.second;
            for (std::size_t i = 1; i < pts.size(); ++i) {
                EXPECT_GT(pts[i][0], pts[i - 1][0]) << key.first << " " << key.second;
                EXPECT_GE(pts[i][1], pts[i - 1][1]) << key.first << " " << key.second;
                EXPECT_GE(pts[i][2], 0.0);
            }
            const bool itk = key.second.rfind("itk-", 0) == 0;
            EXPECT_EQ(pts.back()[0], itk ? 8.0 : 3.0) << key.first << " " << key.second;
        }
        const bool matplotlib = std::system("/usr/bin/python3 -c 'import matplotlib' 2>/dev/null") == 0;
        EXPECT_EQ(m["results"]["itk_race_chart"].get<bool>(), matplotlib);
        EXPECT_EQ(fs::exists(dir / "with" / "itk_race.png"), matplotlib);
    }

    r = runCurvflow(common + (dir / "without").string() + " --no-itk");
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const auto m2 = nlohmann::json::parse(curvflow::readFile(dir / "without" / "manifest.json"));
    EXPECT_FALSE(m2["results"]["itk_available"].get<bool>());
    EXPECT_EQ(m2["results"]["itk_reason"].get<std::string>(), "--no-itk");
    EXPECT_EQ(curvflow::readFile(dir / "without" / "results.csv").find(",itk-"), std::string::npos);
    EXPECT_FALSE(fs::exists(dir / "without" / "itk.csv"));
    EXPECT_FALSE(fs::exists(dir / "without" / "race_curves.csv"));
}
