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

#include "curvature/util/atomic_file.h"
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
    for (const char* sub : {"probe", "render", "smooth", "experiment", "bench", "--threads"}) {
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
