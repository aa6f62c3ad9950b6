// SPDX-License-Identifier: Apache-2.0
/// @file tests/experiments/test_probe_cmd.cc
/// @brief `curvflow probe` end to end: a sphere SDF in a .vdb and a NRRD, points as CSV and as a
/// 3xN NRRD, CSV and NRRD tables out, the manifest beside them, errors as exit codes.
#include <gtest/gtest.h>
#include <openvdb/io/File.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "curvature/fields.h"
#include "curvature/util/atomic_file.h"
#include "curvature/volume_io.h"
#include "tests/support/process.h"

namespace fs = std::filesystem;
using namespace curvflow;
using namespace curvflow::curvature;
using curvflow::test::runCurvflow;

namespace {

fs::path dir() {
    static const fs::path d = [] {
        const fs::path p = fs::temp_directory_path() / ("curvflow-test-probe-cmd-" + std::to_string(::getpid()));
        fs::remove_all(p);
        fs::create_directories(p);
        return p;
    }();
    return d;
}

std::vector<std::vector<std::string>> readCsv(const fs::path& p) {
    std::ifstream in(p);
    std::vector<std::vector<std::string>> rows;
    for (std::string line; std::getline(in, line);) {
        std::vector<std::string> row;
        std::stringstream ss(line);
        for (std::string cell; std::getline(ss, cell, ',');) row.push_back(cell);
        rows.push_back(row);
    }
    return rows;
}

/// Sphere SDF radius 0.5 on [-1,1]^3 at 41^3: a level set in a .vdb and the same as NRRD.
void makeInputs() {
    static bool done = false;
    if (done) return;
    done = true;
    const SphereSdf sphere(Eigen::Vector3d::Zero(), 0.5);
    SampleOptions band;
    band.bandWidth = 0.3;
    openvdb::FloatGrid::Ptr g = sampleFieldOnBox(sphere, 41, Eigen::Vector3d::Constant(-1),
                                                 Eigen::Vector3d::Constant(1), band);
    g->setName("surface");
    openvdb::io::File(dir().string() + "/sphere.vdb").write({g});
    writeNrrd(dir() / "sphere.nrrd", *sampleFieldOnBox(sphere, 41, Eigen::Vector3d::Constant(-1),
                                                       Eigen::Vector3d::Constant(1)));
    std::ofstream csv(dir() / "points.csv");
    csv << "x,y,z\n0.5,0,0\n0,0.3,0.4\n# a comment\n-0.3 0.3 0.3\n";
    NrrdWriteOptions dbl;
    dbl.type = "double";
    writeNrrdArray(dir() / "points.nrrd", {0.5, 0, 0, 0, 0.3, 0.4, -0.3, 0.3, 0.3}, {3, 3}, dbl);
}

}  // namespace

TEST(ProbeCommand, CsvInCsvOutWithManifest) {
    makeInputs();
    const fs::path out = dir() / "run1" / "k.csv";
    const auto r = runCurvflow("--threads 2 probe --input " + (dir() / "sphere.vdb").string() +
                               " --grid surface --points " + (dir() / "points.csv").string() +
                               " --filters bspline3 --measures k1,k2,mean,normal --inside lower --out " +
                               out.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const auto rows = readCsv(out);
    ASSERT_EQ(rows.size(), 4u);
    const std::vector<std::string> header = {"x", "y", "z", "k1", "k2", "mean", "normal_x",
                                             "normal_y", "normal_z", "flags"};
    EXPECT_EQ(rows[0], header);
    for (std::size_t i = 1; i < rows.size(); ++i) {
        ASSERT_EQ(rows[i].size(), header.size());
        const Eigen::Vector3d x(std::stod(rows[i][0]), std::stod(rows[i][1]), std::stod(rows[i][2]));
        const double k = 1.0 / x.norm();
        EXPECT_NEAR(std::stod(rows[i][3]), k, 0.02 * k);
        EXPECT_NEAR(std::stod(rows[i][5]), k, 0.02 * k);
        EXPECT_NEAR(std::stod(rows[i][6]), x.normalized()[0], 1e-2);
        EXPECT_EQ(rows[i][9], "0");
    }
    const auto m = nlohmann::json::parse(readFile(dir() / "run1" / "manifest.json"));
    EXPECT_EQ(m["command"], "probe");
    EXPECT_EQ(m["results"]["points"], 3);
    EXPECT_EQ(m["parameters"]["inside"], "lower");
    EXPECT_EQ(m["threads"], 2);
    EXPECT_EQ(m["inputs"].size(), 2u);
}

TEST(ProbeCommand, NrrdPointsInNrrdTableOutAgreeWithCsv) {
    makeInputs();
    const std::string common = " --filters catmull-rom --measures value,gradient,gauss --inside lower ";
    const auto a = runCurvflow("probe --input " + (dir() / "sphere.nrrd").string() + " --points " +
                               (dir() / "points.nrrd").string() + common + "--out " +
                               (dir() / "run2" / "t.nrrd").string());
    ASSERT_EQ(a.exitCode, 0) << a.err;
    const auto b = runCurvflow("probe --input " + (dir() / "sphere.nrrd").string() + " --points " +
                               (dir() / "points.csv").string() + common + "--out " +
                               (dir() / "run2" / "t.csv").string());
    ASSERT_EQ(b.exitCode, 0) << b.err;
    const NrrdArray t = readNrrdArray(dir() / "run2" / "t.nrrd");
    ASSERT_EQ(t.header.sizes, (std::vector<std::size_t>{9, 3}));  // x,y,z,value,g_xyz,gauss,flags
    EXPECT_EQ(t.header.keyValues.at("columns"), "x,y,z,value,gradient_x,gradient_y,gradient_z,gauss,flags");
    const auto rows = readCsv(dir() / "run2" / "t.csv");
    ASSERT_EQ(rows.size(), 4u);
    for (std::size_t i = 0; i < 3; ++i) {
        for (std::size_t c = 0; c < 9; ++c) {
            EXPECT_DOUBLE_EQ(t.data[i * 9 + c], std::stod(rows[i + 1][c])) << i << "," << c;
        }
        // the dense NRRD has no band: value = |x| - 0.5
        const Eigen::Vector3d x(t.data[i * 9], t.data[i * 9 + 1], t.data[i * 9 + 2]);
        EXPECT_NEAR(t.data[i * 9 + 3], x.norm() - 0.5, 1e-4);
    }
}

TEST(ProbeCommand, ErrorsAreOneLineWithExitCodes) {
    makeInputs();
    const std::string base = "probe --input " + (dir() / "sphere.nrrd").string() + " --points " +
                             (dir() / "points.csv").string() + " --out " + (dir() / "e.csv").string();
    auto r = runCurvflow(base);  // no --inside
    EXPECT_EQ(r.exitCode, 1);
    r = runCurvflow(base + " --inside lower --measures k1,wiggle");
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_NE(r.err.find("wiggle"), std::string::npos) << r.err;
    r = runCurvflow(base + " --inside lower --filters nosuchset");
    EXPECT_EQ(r.exitCode, 1);
    std::ofstream(dir() / "bad.csv") << "x,y,z\n1,2,3\n1,two,3\n";
    r = runCurvflow("probe --input " + (dir() / "sphere.nrrd").string() + " --points " +
                    (dir() / "bad.csv").string() + " --inside lower --out " + (dir() / "e.csv").string());
    EXPECT_EQ(r.exitCode, 2);
    EXPECT_NE(r.err.find("line 3"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(dir() / "e.csv"));
}
