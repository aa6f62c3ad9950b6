// SPDX-License-Identifier: Apache-2.0
/// @file tests/experiments/test_experiments.cc
/// @brief Both experiments end to end at a tiny size: what they write (frames, EXR channels,
/// CSV columns, montage size, manifest) and the crease metrics where the answer is known.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "curvature/util/atomic_file.h"
#include "curvature/volume_io.h"
#include "experiments/common/crease_network.h"
#include "levelset/scenes.h"
#include "render/image_io.h"
#include "tests/support/process.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using namespace curvflow;
using curvflow::test::runCurvflow;

using curvflow::test::TempDir;

namespace {

std::vector<std::string> csvHeader(const fs::path& csv) {
    std::ifstream in(csv);
    std::string line, cell;
    std::getline(in, line);
    std::vector<std::string> cols;
    std::istringstream s(line);
    while (std::getline(s, cell, ',')) cols.push_back(cell);
    return cols;
}

std::size_t csvRows(const fs::path& csv) {
    std::ifstream in(csv);
    std::string line;
    std::size_t n = 0;
    while (std::getline(in, line)) n += line.empty() ? 0 : 1;
    return n - 1;
}

bool has(const std::vector<std::string>& v, const std::string& s) {
    return std::find(v.begin(), v.end(), s) != v.end();
}

}  // namespace

TEST(CreaseExperiment, TinyRunWritesEveryFrameAndRecord) {
    TempDir dir("curvflow-crease");
    const auto r = runCurvflow("--quiet experiment crease --input scene:csg,voxels=24,noise=0.3 "
                               "--iterations 3 --size 64x48 --no-movie --out " + dir.path.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    for (int i = 0; i <= 3; ++i) {  // iteration 0 (the input) and every iteration after it
        char name[16];
        std::snprintf(name, sizeof name, "%04d", i);
        EXPECT_TRUE(fs::exists(dir.path / "frames" / (std::string(name) + ".png"))) << name;
        ASSERT_TRUE(fs::exists(dir.path / "frames" / (std::string(name) + ".exr"))) << name;
    }
    EXPECT_FALSE(fs::exists(dir.path / "frames" / "0004.exr"));
    const render::Image frame = render::readExr(dir.path / "frames" / "0002.exr");
    EXPECT_EQ(frame.width(), 64);
    EXPECT_EQ(frame.height(), 48);
    for (const char* c : {"R", "G", "B", "A", "depth", "k1", "k2", "mean", "gauss", "total"})
        EXPECT_TRUE(frame.hasChannel(c)) << c;

    const auto cols = csvHeader(dir.path / "stats.csv");
    for (const char* c : {"iteration", "time", "dt", "energy", "area", "volume",
                          "crease_area_fraction", "crease_components", "evolve_seconds",
                          "render_seconds"})
        EXPECT_TRUE(has(cols, c)) << c;
    EXPECT_EQ(csvRows(dir.path / "stats.csv"), 4u);

    const auto manifest = nlohmann::json::parse(readFile(dir.path / "manifest.json"));
    EXPECT_EQ(manifest["parameters"]["iterations"], "3");
    EXPECT_EQ(manifest["parameters"]["method"], "aniso");  // a default, recorded
    EXPECT_EQ(manifest["results"]["iterations"], 3);
    EXPECT_TRUE(manifest["phases_seconds"].contains("evolve"));
    EXPECT_TRUE(manifest["phases_seconds"].contains("render"));
    EXPECT_TRUE(fs::exists(dir.path / "montage.png"));
    EXPECT_TRUE(fs::exists(dir.path / "report.txt"));
}

TEST(CreaseExperiment, MontageIsThreeColumnsOfFrames) {
    TempDir dir("curvflow-crease-montage");
    const auto r = runCurvflow("--quiet experiment crease --input scene:sphere,voxels=16 "
                               "--iterations 5 --size 40x30 --no-movie --out " + dir.path.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    // 6 snapshots, 3 columns, 4-pixel gaps: width 3*40 + 4*4 = 136, height 2*30 + 3*4 = 72
    std::ifstream png(dir.path / "montage.png", std::ios::binary);
    unsigned char h[24];
    png.read(reinterpret_cast<char*>(h), 24);
    const auto be32 = [&](int o) { return (h[o] << 24) | (h[o + 1] << 16) | (h[o + 2] << 8) | h[o + 3]; };
    EXPECT_EQ(be32(16), 136);
    EXPECT_EQ(be32(20), 72);
}

TEST(CreaseExperiment, BadInputIsOneLineAndLeavesNoFolder) {
    TempDir dir("curvflow-crease-bad");
    const fs::path out = dir.path / "out";
    const auto r = runCurvflow("--quiet experiment crease --input /no/such/file.vdb --out " +
                               out.string());
    EXPECT_NE(r.exitCode, 0);
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_NE(r.err.find("/no/such/file.vdb"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));
    const auto v = runCurvflow("--quiet experiment crease --iterations 0 --out " + out.string());
    EXPECT_EQ(v.exitCode, 1) << v.err;
    EXPECT_FALSE(fs::exists(out));
}

TEST(CreaseNetwork, NoiseSpotsAreManySmallComponents) {
    // a sphere of radius 12 voxels is far below the threshold (kT = sqrt(2)/12 < 0.25 per
    // voxel); noise of 0.5 voxel breaks the surface into many separate high-curvature spots
    const auto clean = experiments::measureCreaseNetwork(*levelset::makeScene("sphere,voxels=24"));
    EXPECT_EQ(clean.components, 0);
    experiments::CreaseNetworkOptions o;
    o.minComponentVoxels = 1;
    o.thresholdPerVoxel = 0.6;
    const auto noisy =
        experiments::measureCreaseNetwork(*levelset::makeScene("sphere,voxels=24,noise=0.5,seed=3"), o);
    EXPECT_GT(noisy.components, 10);
    EXPECT_LT(noisy.areaFraction, 0.5);
}

TEST(UncertaintyExperiment, PhantomSweepWritesTableMontageAndBestIsovalue) {
    TempDir dir("curvflow-uncertainty");
    // a CT-like phantom: an ellipsoidal bone shell (1000 HU) in soft tissue (40 HU) in air (-1000 HU),
    // smooth edges, on 1 x 1 x 1.5 mm voxels
    openvdb::initialize();
    auto grid = openvdb::FloatGrid::create(-1000.0f);
    grid->setTransform(openvdb::math::Transform::createLinearTransform(openvdb::math::Mat4d(
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.5, 0.0, -16.0, -16.0, -16.0, 1.0)));
    auto acc = grid->getAccessor();
    for (int i = 0; i < 32; ++i)
        for (int j = 0; j < 32; ++j)
            for (int k = 0; k < 22; ++k) {
                const openvdb::Vec3d x = grid->indexToWorld(openvdb::Coord(i, j, k));
                // an ellipsoidal shell, so flowlines curve
                const double r = std::sqrt(x.x() * x.x() / 1.6 + x.y() * x.y() + x.z() * x.z());
                const double soft = 40 + (-1000 - 40) / (1 + std::exp(-(r - 13.0) / 0.8));
                const double bone = 960 / (1 + std::exp(-(r - 9.0) / 0.8)) -
                                    960 / (1 + std::exp(-(r - 6.0) / 0.8));
                acc.setValue(openvdb::Coord(i, j, k), static_cast<float>(soft + bone));
            }
    const fs::path nrrd = dir.path / "phantom.nrrd";
    curvature::writeNrrd(nrrd, *grid);
    const fs::path out = dir.path / "out";
    const auto r = runCurvflow("--quiet experiment uncertainty --input " + nrrd.string() +
                               " --isovalues 300:700:3 --size 64x64 --out " + out.string());
    ASSERT_EQ(r.exitCode, 0) << r.err;
    const auto cols = csvHeader(out / "isovalues.csv");
    for (const char* c : {"isovalue", "area", "flowline_mean", "flowline_p95", "fraction_above"})
        EXPECT_TRUE(has(cols, c)) << c;
    EXPECT_EQ(csvRows(out / "isovalues.csv"), 3u);
    for (const char* f : {"frames/000.exr", "frames/001.exr", "frames/002.exr", "montage.png",
                          "report.txt", "manifest.json"})
        EXPECT_TRUE(fs::exists(out / f)) << f;
    const render::Image f0 = render::readExr(out / "frames" / "000.exr");
    EXPECT_TRUE(f0.hasChannel("flowline"));
    const auto manifest = nlohmann::json::parse(readFile(out / "manifest.json"));
    const double best = manifest["results"]["least_uncertain_isovalue"].get<double>();
    EXPECT_TRUE(best == 300 || best == 500 || best == 700) << best;
}
