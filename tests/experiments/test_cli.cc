// SPDX-License-Identifier: Apache-2.0
/// @file tests/experiments/test_cli.cc
/// @brief The `curvflow` program's conventions: --help, --version, exit codes, and the manifest.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>

#include <cstring>
#include <sstream>
#include <vector>

#include "curvature/util/atomic_file.h"
#include "curvature/util/simd.h"
#include "experiments/common/run.h"
#include "tests/support/process.h"

namespace fs = std::filesystem;
using namespace curvflow;
using namespace curvflow::experiments;
using curvflow::test::runCurvflow;

TEST(Cli, VersionNamesProjectAndRevision) {
    const auto r = runCurvflow("--version");
    EXPECT_EQ(r.exitCode, 0);
    EXPECT_NE(r.out.find("curvflow 0.1.0 (git "), std::string::npos) << r.out;
}

TEST(Cli, HelpListsEverySubcommand) {
    const auto r = runCurvflow("--help");
    EXPECT_EQ(r.exitCode, 0);
    for (const char* sub : {"probe", "render", "smooth", "experiment", "bench", "--threads", "--simd"}) {
        EXPECT_NE(r.out.find(sub), std::string::npos) << sub << " missing from:\n" << r.out;
    }
}

TEST(Cli, EverySubcommandHasHelp) {
    for (const char* sub : {"probe", "render", "smooth", "experiment", "bench"}) {
        const auto r = runCurvflow(std::string(sub) + " --help");
        EXPECT_EQ(r.exitCode, 0) << sub;
        EXPECT_NE(r.out.find("Usage:"), std::string::npos) << sub;
    }
}

TEST(Cli, UnknownOptionIsAUsageErrorOnOneLine) {
    const auto r = runCurvflow("experiment crease --no-such-option");
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_NE(r.err.find("no-such-option"), std::string::npos) << r.err;
    // one line: the message and its newline, nothing else
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

TEST(Manifest, RecordsEveryOptionWithDefaultsAndWritesAtomically) {
    CLI::App app{"test"};
    app.option_defaults()->always_capture_default();
    int iterations = 10;
    double dt = 0.5;
    std::string method = "aniso";
    bool flag = false;
    app.add_option("--iterations", iterations);
    app.add_option("--dt-factor", dt);
    app.add_option("--method", method);
    app.add_flag("--verbose", flag);
    app.parse("--method iso", false);  // string form: CLI11 2.1's vector form takes argv reversed

    GlobalOptions g;
    g.threads = 2;
    Manifest m("test", g);
    m.recordOptions(app);
    m.addPhaseSeconds("evolve", 1.0);
    m.addPhaseSeconds("evolve", 0.5);
    const fs::path dir = fs::temp_directory_path() / ("curvflow-manifest-" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    writeFileAtomically(dir / "input.txt", "abc");
    m.addInput(dir / "input.txt", "scene");
    m.write(dir);

    const auto j = nlohmann::json::parse(readFile(dir / "manifest.json"));
    EXPECT_EQ(j["parameters"]["iterations"], "10");
    EXPECT_EQ(j["parameters"]["dt-factor"], "0.5");
    EXPECT_EQ(j["parameters"]["method"], "iso");
    EXPECT_EQ(j["parameters"]["verbose"], false);
    EXPECT_EQ(j["threads"], 2);
    EXPECT_DOUBLE_EQ(j["phases_seconds"]["evolve"].get<double>(), 1.5);
    EXPECT_EQ(j["inputs"][0]["sha256"],
              "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    EXPECT_TRUE(j["version"].contains("git"));
    EXPECT_TRUE(j.contains("wall_seconds"));
    fs::remove_all(dir);
}

namespace {

fs::path freshDir(const std::string& name) {
    const fs::path p = fs::temp_directory_path() / (name + "-" + std::to_string(::getpid()));
    fs::remove_all(p);
    return p;
}

openvdb::FloatGrid::Ptr readSurface(const fs::path& file) {
    openvdb::initialize();
    openvdb::io::File f(file.string());
    f.open();
    auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(f.readGrid("surface"));
    f.close();
    return grid;
}

/// stats.csv without its two timing columns (seconds, renorm_seconds).
std::vector<std::string> statsWithoutTimes(const fs::path& csv) {
    std::istringstream in(readFile(csv));
    std::vector<std::string> rows;
    for (std::string line; std::getline(in, line);) {
        std::istringstream cells(line);
        std::string cell, kept;
        for (int c = 0; std::getline(cells, cell, ','); ++c) {
            if (c != 11 && c != 12) kept += cell + ",";
        }
        rows.push_back(kept);
    }
    return rows;
}

}  // namespace

// `--simd scalar` runs every kernel's plain instantiation, the default the CPU's best: the
// level set they leave is the same voxel for voxel and bit for bit, and each manifest says
// which instruction set ran.
TEST(SimdOption, ScalarAndDefaultSmoothGiveTheSameVoxelsAndTheManifestSaysWhichRan) {
    const fs::path scalarDir = freshDir("curvflow-simd-scalar"), defaultDir = freshDir("curvflow-simd-default");
    const std::string run = " --quiet smooth --scene csg,voxels=32,noise=0.3,seed=5 --method aniso "
                            "--iterations 4 --out ";
    auto r = runCurvflow("--simd scalar" + run + scalarDir.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    r = runCurvflow(run + defaultDir.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;

    const auto a = readSurface(scalarDir / "final.vdb"), b = readSurface(defaultDir / "final.vdb");
    ASSERT_TRUE(a && b);
    ASSERT_EQ(a->activeVoxelCount(), b->activeVoxelCount());
    ASSERT_GT(a->activeVoxelCount(), 1000u);
    const auto bAcc = b->getConstAccessor();
    std::size_t differ = 0;
    for (auto it = a->cbeginValueOn(); it; ++it) {
        float vb = 0.0f;
        const bool on = bAcc.probeValue(it.getCoord(), vb);
        const float va = *it;
        if (!on || std::memcmp(&va, &vb, sizeof va) != 0) ++differ;
    }
    EXPECT_EQ(differ, 0u) << "voxels whose value or state differ";
    EXPECT_EQ(statsWithoutTimes(scalarDir / "stats.csv"), statsWithoutTimes(defaultDir / "stats.csv"));

    const auto ms = nlohmann::json::parse(readFile(scalarDir / "manifest.json"));
    const auto md = nlohmann::json::parse(readFile(defaultDir / "manifest.json"));
    EXPECT_EQ(ms["simd"], "scalar");
    // the default is the start-up setting, which this test process shares with its child
    EXPECT_EQ(md["simd"], curvflow::simd::name(curvflow::simd::active()));
    fs::remove_all(scalarDir);
    fs::remove_all(defaultDir);
}

// Given, --simd wins over the environment's CURVFLOW_SIMD; an unknown value is a usage error.
TEST(SimdOption, TheOptionOverridesTheEnvironmentAndBadValuesAreOneLine) {
    const fs::path out = freshDir("curvflow-simd-env");
    const std::string run = " --quiet smooth --scene sphere,voxels=16 --method iso "
                            "--iterations 1 --out " + out.string();
    auto r = curvflow::test::runCommand("CURVFLOW_SIMD=scalar " + curvflow::test::curvflowBinary() + run);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    EXPECT_EQ(nlohmann::json::parse(readFile(out / "manifest.json"))["simd"], "scalar");
    fs::remove_all(out);
    r = curvflow::test::runCommand("CURVFLOW_SIMD=scalar " + curvflow::test::curvflowBinary() +
                                   " --simd auto" + run);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    EXPECT_EQ(nlohmann::json::parse(readFile(out / "manifest.json"))["simd"],
              curvflow::simd::name(curvflow::simd::cpuBest()));
    fs::remove_all(out);

    r = runCurvflow("--simd sse" + run);
    EXPECT_EQ(r.exitCode, 1);
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_NE(r.err.find("--simd"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));
}
