// SPDX-License-Identifier: Apache-2.0
/// @file tests/experiments/test_levelset_study.cc
/// @brief The level-set and stability parts of `experiment convergence`, task by task through
/// a TaskContext (no program needed): MCF on a sphere converges in dx against
/// r^2 = r0^2 - 4t, stable and unstable stability points, the csg edge measure, and a tiny
/// sweep whose shards collect to the single run's CSVs, with report and charts.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <set>
#include <string>

#include "curvature/util/error.h"
#include "experiments/common/levelset_study.h"
#include "experiments/common/sweep.h"
#include "levelset/scenes.h"

using namespace curvflow;
using namespace curvflow::experiments;
namespace fs = std::filesystem;

namespace {

struct OpenVdbInit {
    OpenVdbInit() { openvdb::initialize(); }
} init;

fs::path tempDir(const std::string& name) {
    const fs::path d = fs::temp_directory_path() /
                       ("curvflow_lsstudy_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(d);
    return d;
}

/// One task run through a TaskContext: its rows of `table` as column -> cell.
std::vector<std::map<std::string, std::string>> runTask(const SweepTask& task,
                                                        const std::string& table,
                                                        const fs::path& dir) {
    const std::vector<SweepTable> tables = levelsetStudyTables();
    Progress progress;
    TaskContext ctx(0, task, dir, tables, progress);
    runLevelsetStudyTask(ctx);
    std::vector<std::string> columns;
    for (const SweepTable& t : tables)
        if (t.name == table) columns = t.columns;
    std::vector<std::map<std::string, std::string>> out;
    auto it = ctx.rows().find(table);
    if (it == ctx.rows().end()) return out;
    for (const auto& row : it->second) {
        EXPECT_EQ(row.size(), columns.size());
        std::map<std::string, std::string> m;
        for (std::size_t i = 0; i < row.size() && i < columns.size(); ++i) m[columns[i]] = row[i];
        out.push_back(m);
    }
    return out;
}

double num(const std::map<std::string, std::string>& row, const std::string& column) {
    auto it = row.find(column);
    EXPECT_NE(it, row.end()) << column;
    return it == row.end() ? std::nan("") : std::strtod(it->second.c_str(), nullptr);
}


}  // namespace

TEST(LevelsetStudy, TasksOptionsAndErrors) {
    LevelsetStudyOptions o;
    CLI::App app;
    o.addTo(app);
    app.parse("--ls-resolutions 16,32 --stability-factors 0.5,4 --stability-methods mcf,fourth",
              false);
    EXPECT_EQ(o.resolutions, "16,32");
    const auto all = levelsetStudyTasks(o, {"levelset", "stability", "curvature"});
    const int mus = 6;  // the default --ls-conductances list, then iso
    ASSERT_EQ(all.size(), std::size_t(2 + 2 + mus + 1 + 2 * 2));
    std::set<std::string> labels, kinds;
    for (const SweepTask& t : all) {
        EXPECT_TRUE(isLevelsetStudyTask(t)) << t.label;
        EXPECT_TRUE(labels.insert(t.label).second) << "duplicate label " << t.label;
        kinds.insert(t.params.at("kind").get<std::string>());
    }
    EXPECT_EQ(kinds, (std::set<std::string>{"levelset-mcf", "levelset-drift", "levelset-edges",
                                            "stability"}));
    EXPECT_EQ(levelsetStudyTasks(o, {"stability"}).size(), 4u);
    EXPECT_TRUE(levelsetStudyTasks(o, {"curvature"}).empty());
    EXPECT_FALSE(isLevelsetStudyTask(SweepTask{"x", {{"kind", "curvature"}}}));

    auto bad = [](auto change) {
        LevelsetStudyOptions b;
        change(b);
        return b;
    };
    EXPECT_THROW(levelsetStudyTasks(bad([](auto& b) { b.resolutions = "16,abc"; }), {"levelset"}),
                 ConfigError);
    EXPECT_THROW(levelsetStudyTasks(bad([](auto& b) { b.mcfTime = 0.2; }), {"levelset"}),
                 ConfigError);
    EXPECT_THROW(levelsetStudyTasks(bad([](auto& b) { b.conductances = "0.1,-1"; }),
                                    {"levelset"}),
                 ConfigError);
    EXPECT_THROW(levelsetStudyTasks(bad([](auto& b) { b.stabilityMethods = "mcf,heat"; }),
                                    {"stability"}),
                 ConfigError);
    EXPECT_THROW(levelsetStudyTasks(bad([](auto& b) { b.stabilityScene = "cube"; }),
                                    {"stability"}),
                 ConfigError);
    Progress progress;
    const auto tables = levelsetStudyTables();
    SweepTask foreign{"x", {{"kind", "curvature"}}};
    TaskContext ctx(0, foreign, tempDir("foreign"), tables, progress);
    EXPECT_THROW(runLevelsetStudyTask(ctx), ConfigError);
}

TEST(LevelsetStudy, SphereMcfConvergesAtLeastLinearlyInDx) {
    // Same world sphere (radius 1), same simulated time, dx halved: r(T) = sqrt(1 - 4T).
    LevelsetStudyOptions o;
    o.resolutions = "24,48";
    o.mcfTime = 0.03;
    const auto tasks = levelsetStudyTasks(o, {"levelset"});
    const fs::path dir = tempDir("mcf");
    double err[2], errVolume[2], dx[2];
    for (int i = 0; i < 2; ++i) {
        const auto rows = runTask(tasks[i], "levelset_mcf", dir);
        ASSERT_EQ(rows.size(), 1u);
        const auto& r = rows[0];
        EXPECT_EQ(r.at("status"), "ok");
        EXPECT_NEAR(num(r, "time"), 0.03, 1e-9);
        EXPECT_NEAR(num(r, "radius_exact"), std::sqrt(1.0 - 0.12), 1e-9);  // CSV: 10 digits
        dx[i] = num(r, "dx");
        err[i] = std::abs(num(r, "error_mean"));
        errVolume[i] = std::abs(num(r, "error_volume"));
        // the measures themselves are exact to far below the flow's error on the input SDF
        EXPECT_LT(std::abs(num(r, "initial_error_mean")), 0.01 * dx[i]);
        std::printf("[mcf] voxels %s: radius %s (volume %s, area %s), exact %s, error %.3g "
                    "world = %.3g dx\n", r.at("voxels").c_str(), r.at("radius_mean").c_str(),
                    r.at("radius_volume").c_str(), r.at("radius_area").c_str(),
                    r.at("radius_exact").c_str(), err[i], err[i] / dx[i]);
        EXPECT_LT(err[i], 0.25 * dx[i]);
        // the volume- and area-based radii agree with the law to a fraction of a voxel too
        EXPECT_LT(std::abs(num(r, "error_volume")), 0.25 * dx[i]);
        EXPECT_LT(std::abs(num(r, "error_area")), 0.25 * dx[i]);
    }
    EXPECT_NEAR(dx[0] / dx[1], 2.0, 1e-8);
    const double order = std::log(err[0] / err[1]) / std::log(dx[0] / dx[1]);
    const double orderVolume = std::log(errVolume[0] / errVolume[1]) / std::log(dx[0] / dx[1]);
    std::printf("[mcf] observed order %.2f (zero crossing), %.2f (volume)\n", order, orderVolume);
    // The scheme promises O(dx^2) in space and O(dt) = O(dx^2) in time, but per-step effects
    // (renormalisation) put a floor near 1e-4 world under the error at finer grids
    // (docs/studies.md, the level-set and stability parts), so the bound asserts at least
    // linear convergence.
    EXPECT_GE(order, 0.8);
    EXPECT_GE(orderVolume, 0.8);
    fs::remove_all(dir);
}

TEST(LevelsetStudy, StableAndUnstablePoints) {
    LevelsetStudyOptions o;
    o.stabilityMethods = "mcf,fourth";
    o.stabilityFactors = "0.5,4";
    o.stabilityIterations = 30;
    o.stabilityScene = "sphere,voxels=24,noise=0.3,seed=1";
    const auto tasks = levelsetStudyTasks(o, {"stability"});
    ASSERT_EQ(tasks.size(), 4u);  // mcf 0.5, mcf 4, fourth 0.5, fourth 4
    const fs::path dir = tempDir("stab");
    std::map<std::string, std::map<std::string, std::string>> rows;
    for (int i : {0, 2, 3}) {
        const auto r = runTask(tasks[i], "stability", dir);
        ASSERT_EQ(r.size(), 1u);
        rows[tasks[i].label] = r[0];
        std::printf("[stability] %s: %s (%s), max energy ratio %s\n", tasks[i].label.c_str(),
                    r[0].at("status").c_str(), r[0].at("reason").c_str(),
                    r[0].at("energy_max_ratio").c_str());
    }
    const auto& mcf = rows["stability mcf dt=0.5x"];
    EXPECT_EQ(mcf.at("status"), "ok");
    EXPECT_EQ(mcf.at("bounded"), "1");
    EXPECT_EQ(num(mcf, "iterations"), 30);
    EXPECT_LE(num(mcf, "energy_max_ratio"), 1.0 + 1e-9);  // smoothing never raises the energy
    const auto& ok = rows["stability fourth dt=0.5x"];
    EXPECT_EQ(ok.at("status"), "ok");
    EXPECT_EQ(num(ok, "iterations"), 30);
    EXPECT_LE(num(ok, "energy_max_ratio"), 1.01);
    const auto& bad = rows["stability fourth dt=4x"];
    EXPECT_EQ(bad.at("status"), "diverged");
    EXPECT_EQ(bad.at("bounded"), "0");
    EXPECT_LT(num(bad, "iterations"), 30);
    EXPECT_GT(num(bad, "failed_at"), 0);
    EXPECT_NEAR(num(bad, "dt") / num(bad, "stable_dt"), 4.0, 1e-8);
    fs::remove_all(dir);
}

TEST(LevelsetStudy, CsgEdgeDistanceAndEdgeRetention) {
    const levelset::SceneSpec csg = levelset::parseSceneSpec("csg");
    for (const levelset::CreaseSample& c : levelset::sceneCreases(csg))
        EXPECT_NEAR(csgEdgeDistance(c.pointWorld), 0.0, 1e-12);
    EXPECT_NEAR(csgEdgeDistance(openvdb::Vec3d(1.0, 0.0, 0.0)), 0.55, 1e-12);   // face centre
    EXPECT_NEAR(csgEdgeDistance(openvdb::Vec3d(0.0, 0.0, 0.9)), 0.4, 1e-12);    // cap centre
    EXPECT_NEAR(csgEdgeDistance(openvdb::Vec3d(0.0, 0.4, 0.7)), 0.15, 1e-12);   // on the tube

    LevelsetStudyOptions o;
    o.resolutions = "16";
    o.conductances = "0.1";
    o.edgeVoxels = 32;
    o.edgeIterations = 20;
    const auto tasks = levelsetStudyTasks(o, {"levelset"});
    const fs::path dir = tempDir("edges");
    std::map<std::string, std::map<std::string, std::string>> rows;
    for (const SweepTask& t : tasks) {
        if (t.params.at("kind") != "levelset-edges") continue;
        const auto r = runTask(t, "levelset_edges", dir);
        ASSERT_EQ(r.size(), 1u);
        rows[r[0].at("method")] = r[0];
        std::printf("[edges] %s: faces %s -> %s (clean %s), near edges %s -> %s (clean %s), "
                    "convex offset %s\n", t.label.c_str(), r[0].at("face_rms_before").c_str(),
                    r[0].at("face_rms").c_str(), r[0].at("face_rms_clean").c_str(),
                    r[0].at("edge_rms_before").c_str(), r[0].at("edge_rms").c_str(),
                    r[0].at("edge_rms_clean").c_str(), r[0].at("convex_offset").c_str());
    }
    ASSERT_EQ(rows.size(), 2u);
    const auto &an = rows["aniso"], &is = rows["iso"];
    EXPECT_EQ(is.at("conductance"), "inf");
    // the clean discretisation is within a fraction of a voxel everywhere
    EXPECT_LT(num(an, "face_rms_clean"), 0.1);
    EXPECT_LT(num(an, "edge_rms_clean"), 0.3);
    // both remove noise from the faces; anisotropic keeps the edges closer than isotropic
    EXPECT_LT(num(an, "face_rms"), 0.6 * num(an, "face_rms_before"));
    EXPECT_LT(num(is, "face_rms"), 0.6 * num(is, "face_rms_before"));
    EXPECT_LT(num(an, "edge_rms"), num(is, "edge_rms"));
    EXPECT_LT(num(an, "convex_offset"), num(is, "convex_offset"));
    fs::remove_all(dir);
}

TEST(LevelsetStudy, TinySweepShardsCollectToTheSingleRunWithReportAndCharts) {
    LevelsetStudyOptions o;
    o.resolutions = "16,32";
    o.mcfTime = 0.02;
    o.driftIterations = 5;
    o.conductances = "0.1";
    o.edgeVoxels = 24;
    o.edgeIterations = 3;
    o.stabilityMethods = "mcf,fourth";
    o.stabilityFactors = "0.5,4";
    o.stabilityIterations = 6;
    o.stabilityScene = "sphere,voxels=16,noise=0.3,seed=1";
    SweepDefinition def;
    def.experiment = "lsstudy-test";
    def.tables = levelsetStudyTables();
    def.tasks = levelsetStudyTasks(o, {"levelset", "stability"});
    def.parameters = {{"ls-resolutions", o.resolutions}};
    def.run = runLevelsetStudyTask;
    registerSweepFinish(def.experiment, finishLevelsetStudy);
    GlobalOptions global;
    global.quiet = true;
    const fs::path single = tempDir("single"), a = tempDir("shard0"), b = tempDir("shard1"),
                   merged = tempDir("merged");
    {
        Manifest m("test", global);
        ASSERT_EQ(runSweep(def, finishLevelsetStudy, ShardOptions{}, single, m, global), 0);
    }
    for (int i = 0; i < 2; ++i) {
        Manifest m("test", global);
        ShardOptions s;
        s.taskIndex = i;
        s.taskCount = 2;
        ASSERT_EQ(runSweep(def, finishLevelsetStudy, s, i ? b : a, m, global), 0);
    }
    ASSERT_EQ(collectSweep({a, b}, merged, global), 0);
    for (const SweepTable& t : def.tables) {
        const CsvTable x = readCsv(single / (t.name + ".csv"));
        const CsvTable y = readCsv(merged / (t.name + ".csv"));
        ASSERT_EQ(x.columns, y.columns) << t.name;
        ASSERT_EQ(x.rows.size(), y.rows.size()) << t.name;
        EXPECT_FALSE(x.rows.empty()) << t.name;
        const std::set<std::string> timing(t.timingColumns.begin(), t.timingColumns.end());
        for (std::size_t r = 0; r < x.rows.size(); ++r) {
            for (std::size_t c = 0; c < x.columns.size(); ++c) {
                if (!timing.count(x.columns[c])) {
                    EXPECT_EQ(x.rows[r][c], y.rows[r][c]) << t.name << " " << x.columns[c];
                }
            }
        }
    }
    for (const fs::path& d : {single, merged}) {
        EXPECT_TRUE(fs::exists(d / "levelset_report.md")) << d;
        for (const char* chart : {"levelset_mcf", "levelset_mcf_speed", "levelset_drift",
                                  "levelset_drift_speed", "levelset_edges",
                                  "levelset_edges_speed", "stability", "stability_speed"}) {
            EXPECT_TRUE(fs::exists(d / (std::string(chart) + ".png"))) << d << " " << chart;
            EXPECT_TRUE(fs::exists(d / (std::string(chart) + ".svg"))) << d << " " << chart;
        }
    }
    const std::string report = [&] {
        std::ifstream in(single / "levelset_report.md");
        return std::string(std::istreambuf_iterator<char>(in), {});
    }();
    EXPECT_NE(report.find("Observed orders"), std::string::npos);
    EXPECT_NE(report.find("fourth: bounded up to 0.5 x its bound, fails from 4 x"),
              std::string::npos)
        << report;
    for (const fs::path& d : {single, a, b, merged}) fs::remove_all(d);
}
