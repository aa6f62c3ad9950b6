// SPDX-License-Identifier: Apache-2.0
/// Scenes, spec parsing, mesh and volume conversion: analytic oracles. (The surface
/// measures: test_surface_measures.cc.)
#include <gtest/gtest.h>
#include <openvdb/tools/Interpolation.h>

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "curvature/util/error.h"
#include "levelset/narrow_band.h"
#include "levelset/scenes.h"

using namespace curvflow;
using namespace curvflow::levelset;

TEST(SceneSpec, ParsesAndRoundTrips) {
    const SceneSpec s = parseSceneSpec("csg,voxels=48,noise=0.5,seed=7,band=4");
    EXPECT_EQ(s.name, "csg");
    EXPECT_EQ(s.voxels, 48);
    EXPECT_DOUBLE_EQ(s.noiseVoxels, 0.5);
    EXPECT_EQ(s.seed, 7u);
    EXPECT_EQ(s.halfWidthVoxels, 4);
    EXPECT_DOUBLE_EQ(s.voxelSize(), 2.0 / 48);
    const SceneSpec t = parseSceneSpec(s.toString());
    EXPECT_EQ(t.toString(), s.toString());
    EXPECT_EQ(parseSceneSpec("torus").voxels, 64);
}

TEST(SceneSpec, RejectsBadSpecs) {
    EXPECT_THROW(parseSceneSpec("cube"), ConfigError);
    EXPECT_THROW(parseSceneSpec("sphere,voxels=4"), ConfigError);
    EXPECT_THROW(parseSceneSpec("sphere,voxels=abc"), ConfigError);
    EXPECT_THROW(parseSceneSpec("sphere,colour=red"), ConfigError);
    EXPECT_THROW(parseSceneSpec("sphere,noise"), ConfigError);
}

TEST(Scenes, CleanSceneIsTheExactSignedDistanceOnItsBand) {
    for (const std::string& name : sceneNames()) {
        const SceneSpec spec = parseSceneSpec(name + ",voxels=32");
        auto grid = makeScene(spec);
        EXPECT_EQ(grid->getGridClass(), openvdb::GRID_LEVEL_SET);
        EXPECT_EQ(grid->getName(), "surface");
        EXPECT_EQ(bandHalfWidthVoxels(*grid), 3);
        std::size_t n = 0;
        for (auto it = grid->cbeginValueOn(); it; ++it, ++n) {
            const double d = sceneDistance(spec, grid->indexToWorld(it.getCoord()));
            // float storage; csg's min() is exact outside and near the surface
            if (std::abs(d) < spec.voxelSize()) {
                ASSERT_NEAR(*it, d, 1e-6) << name;
            }
        }
        EXPECT_GT(n, 1000u);
        // inside is negative, far outside positive (background)
        auto acc = grid->getConstAccessor();
        EXPECT_LT(acc.getValue(openvdb::Coord(0, 0, 0)) * (name == "torus" ? -1 : 1), 0.f) << name;
        EXPECT_GT(acc.getValue(openvdb::Coord(100, 100, 100)), 0.f);
    }
}

TEST(Scenes, NoiseIsSeededAndHasTheRequestedAmplitude) {
    auto a = makeScene("sphere,voxels=32,noise=0.5,seed=3");
    auto b = makeScene("sphere,voxels=32,noise=0.5,seed=3");
    auto c = makeScene("sphere,voxels=32,noise=0.5,seed=4");
    auto accB = b->getConstAccessor(), accC = c->getConstAccessor();
    std::size_t same = 0, differ = 0;
    for (auto it = a->cbeginValueOn(); it; ++it) {
        same += (*it == accB.getValue(it.getCoord()));
        differ += (*it != accC.getValue(it.getCoord()));
        ASSERT_TRUE(accB.isValueOn(it.getCoord()));
    }
    EXPECT_EQ(same, a->activeVoxelCount());
    EXPECT_GT(differ, a->activeVoxelCount() / 2);
    const SceneSpec truth = parseSceneSpec("sphere,voxels=32");
    const ShapeError noisy = shapeError(*a, truth);
    const ShapeError clean = shapeError(*makeScene(truth), truth);
    EXPECT_LT(clean.rmsVoxels, 0.05);
    EXPECT_GT(noisy.rmsVoxels, 0.1);  // uniform +-0.5 has RMS 0.29 before renormalisation
    EXPECT_LT(noisy.rmsVoxels, 0.5);
}

TEST(Scenes, CsgCreasesAreSharpWhenClean) {
    const SceneSpec spec = parseSceneSpec("csg,voxels=40");
    auto grid = makeScene(spec);
    const auto creases = sceneCreases(spec);
    ASSERT_EQ(creases.size(), 28u);
    for (const CreaseSample& c : creases) {
        EXPECT_NEAR(sceneDistance(spec, c.pointWorld), 0.0, 1e-12);
        const double off = creaseOffsetVoxels(*grid, c);
        ASSERT_TRUE(std::isfinite(off));
        EXPECT_LT(std::abs(off), 0.3) << c.pointWorld;  // trilinear reconstruction of a kink
    }
    EXPECT_TRUE(sceneCreases(parseSceneSpec("sphere")).empty());
}

namespace {
std::filesystem::path tempFile(const std::string& name, const std::string& text) {
    const auto p = std::filesystem::temp_directory_path() / ("curvflow_levelset_" + name);
    std::ofstream(p) << text;
    return p;
}
}  // namespace

TEST(Mesh, ObjOffPlyCubesBecomeTheSameLevelSet) {
    const std::string v = "0 0 0\n2 0 0\n2 2 0\n0 2 0\n0 0 2\n2 0 2\n2 2 2\n0 2 2\n";
    const char* faces[6] = {"0 3 2 1", "4 5 6 7", "0 1 5 4", "2 3 7 6", "1 2 6 5", "0 4 7 3"};
    std::string obj, off = "OFF\n8 6 0\n" + v, ply =
        "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\n"
        "property float z\nelement face 6\nproperty list uchar int vertex_indices\nend_header\n" + v;
    std::istringstream vs(v);
    std::string line;
    while (std::getline(vs, line)) obj += "v " + line + "\n";
    for (const char* f : faces) {
        std::istringstream fs(f);
        int i;
        obj += "f";
        while (fs >> i) obj += " " + std::to_string(i + 1);
        obj += "\n";
        off += std::string("4 ") + f + "\n";
        ply += std::string("4 ") + f + "\n";
    }
    for (const auto& [ext, text] : {std::pair<std::string, std::string>{".obj", obj},
                                    {".off", off}, {".ply", ply}}) {
        auto grid = meshToLevelSet(tempFile("cube" + ext, text), 32);
        EXPECT_EQ(grid->getGridClass(), openvdb::GRID_LEVEL_SET);
        EXPECT_DOUBLE_EQ(grid->voxelSize()[0], 2.0 / 32);
        openvdb::tools::GridSampler<openvdb::FloatGrid, openvdb::tools::BoxSampler> s(*grid);
        EXPECT_NEAR(s.wsSample(openvdb::Vec3d(1.0, 1.0, 2.05)), 0.05, 1e-3) << ext;
        EXPECT_NEAR(s.wsSample(openvdb::Vec3d(1.0, 1.0, 1.95)), -0.05, 1e-3) << ext;
        EXPECT_LT(s.wsSample(openvdb::Vec3d(1.0, 1.0, 1.0)), 0.f) << ext;
    }
    EXPECT_THROW(meshToLevelSet("/nonexistent/x.obj", 32), IoError);
    EXPECT_THROW(meshToLevelSet(tempFile("bad.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n"), 32), IoError);
}

TEST(Volume, IsosurfaceOfAScalarVolumeBecomesALevelSet) {
    // f = 1 - |x| ("inside higher", CT-like) sampled densely; the 0.5 isosurface: radius 0.5.
    auto vol = openvdb::FloatGrid::create(0.f);
    const double dx = 1.0 / 32;
    vol->setTransform(openvdb::math::Transform::createLinearTransform(dx));
    auto acc = vol->getAccessor();
    for (int i = -32; i <= 32; ++i)
        for (int j = -32; j <= 32; ++j)
            for (int k = -32; k <= 32; ++k)
                acc.setValue(openvdb::Coord(i, j, k),
                             float(1.0 - std::sqrt(double(i * i + j * j + k * k)) * dx));
    for (bool higher : {true, false}) {
        auto src = vol;
        if (!higher) {  // f = |x| - 1: inside lower
            src = vol->deepCopy();
            for (auto it = src->tree().beginValueOn(); it; ++it) it.setValue(-*it);
        }
        auto ls = volumeToLevelSet(*src, higher ? 0.5 : -0.5, higher);
        const SceneSpec unit = parseSceneSpec("sphere");
        std::size_t n = 0;
        double worst = 0.0;
        for (auto it = ls->cbeginValueOn(); it; ++it) {
            const openvdb::Vec3d x = ls->indexToWorld(it.getCoord());
            if (std::abs(*it) > dx) continue;
            worst = std::max(worst, std::abs(*it - (x.length() - 0.5)));
            ++n;
        }
        EXPECT_GT(n, 500u);
        EXPECT_LT(worst, 0.25 * dx) << "insideHigher " << higher;
        (void)unit;
    }
    EXPECT_THROW(volumeToLevelSet(*vol, 5.0, true), ConfigError);
}
