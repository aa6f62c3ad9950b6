// SPDX-License-Identifier: Apache-2.0
/// @file tests/render/test_render_determinism.cc
/// @brief Images are pure functions of the settings: thread count, tile size and empty-space
/// skipping change no bit; skipping takes strictly fewer samples; the pixel trace reproduces
/// the pixel.
#include <gtest/gtest.h>

#include <cstring>

#include "curvature/util/error.h"

#include "render/render.h"
#include "tests/render/render_scenes.h"

namespace curvflow::render {
namespace {

openvdb::FloatGrid::Ptr torus() {
    return test::bandGrid([](const Eigen::Vector3d& x) { return test::torusSdf(x, 0.6, 0.25); },
                          0.9, 0.03, 3.0);
}

RenderSettings settings(Mode mode) {
    RenderSettings s;
    s.camera = Camera::perspective({0.4, -2.2, 1.6}, {0, 0, 0}, {0, 0, 1}, 45.0, {61, 47});
    s.mode = mode;
    s.aovs = {"depth", "k1", "k2", "normal"};
    s.transfer = TransferFunction::preset(mode == Mode::Surface ? "mean" : "total", 4.0);
    if (mode == Mode::Volume) {
        s.transfer.addOpacity([] {
            Stage o;
            o.kind = Stage::Kind::LevoyOpacity;
            o.widthVoxels = 1.5;
            o.alphaMax = 0.6;
            return o;
        }());
    }
    return s;
}

bool identical(const Image& a, const Image& b) {
    if (a.channelNames() != b.channelNames()) return false;
    for (int c = 0; c < a.channelCount(); ++c) {
        if (std::memcmp(a.channel(c).data(), b.channel(c).data(), a.channel(c).size() * 4) != 0)
            return false;
    }
    return true;
}

class Determinism : public ::testing::TestWithParam<Mode> {};

TEST_P(Determinism, OneAndTwoThreadsAndAnyTileSizeAreBitIdentical) {
    auto grid = torus();
    RenderSettings s = settings(GetParam());
    s.threads = 1;
    const Image serial = render(*grid, s);
    s.threads = 2;
    const Image two = render(*grid, s);
    s.tileSize = 7;
    const Image tiles7 = render(*grid, s);
    EXPECT_TRUE(identical(serial, two));
    EXPECT_TRUE(identical(serial, tiles7));
    double alpha = 0.0;
    for (float a : serial.channel("A")) alpha += a;
    EXPECT_GT(alpha, 100.0);
}

TEST_P(Determinism, SkippingChangesNoPixelAndTakesFewerSamples) {
    auto grid = torus();
    RenderSettings s = settings(GetParam());
    s.distanceStepping = false;  // sphere tracing visits other lattice points in the gaps
    RenderStats on, off;
    const Image a = render(*grid, s, &on);
    s.skipEmpty = false;
    const Image b = render(*grid, s, &off);
    EXPECT_TRUE(identical(a, b));
    EXPECT_LT(on.samples, off.samples);
    EXPECT_GT(on.lengthSkippedWorld, 0.0);
    EXPECT_EQ(off.lengthSkippedWorld, 0.0);
    EXPECT_NEAR(on.lengthSkippedWorld + on.lengthMarchedWorld, off.lengthMarchedWorld,
                1e-9 * off.lengthMarchedWorld);
}

TEST_P(Determinism, PixelTraceReproducesThePixel) {
    auto grid = torus();
    RenderSettings s = settings(GetParam());
    const Image img = render(*grid, s);
    int checked = 0;
    for (int y = 5; y < 47; y += 9) {
        for (int x = 3; x < 61; x += 11) {
            std::vector<float> px;
            const auto trace = tracePixel(*grid, s, x, y, &px);
            ASSERT_EQ(px.size(), std::size_t(img.channelCount()));
            for (int c = 0; c < img.channelCount(); ++c) EXPECT_EQ(px[c], img.at(c, x, y));
            if (img.at(3, x, y) > 0) {
                ++checked;
                EXPECT_FALSE(trace.empty());
                EXPECT_FALSE(formatTrace(trace).empty());
            }
        }
    }
    EXPECT_GT(checked, 3);
    EXPECT_THROW(tracePixel(*grid, s, 61, 0), ConfigError);
}

// Sphere tracing on the lattice (level sets) finds the same crossings with fewer samples.
TEST(DistanceStepping, SameSurfaceFewerSamples) {
    auto grid = torus();
    RenderSettings s = settings(Mode::Surface);
    s.distanceStepping = false;
    RenderStats plain, traced;
    const Image a = render(*grid, s, &plain);
    s.distanceStepping = true;
    const Image b = render(*grid, s, &traced);
    EXPECT_LT(traced.samples * 2, plain.samples);
    EXPECT_EQ(traced.hits, plain.hits);
    const auto &da = a.channel("depth"), &db = b.channel("depth");
    const auto &ka = a.channel("k1"), &kb = b.channel("k1");
    for (std::size_t i = 0; i < da.size(); ++i) {
        EXPECT_NEAR(da[i], db[i], 1e-3 * 0.03);  // refinement tolerance: 1e-3 voxel
        EXPECT_NEAR(ka[i], kb[i], 1e-3);
    }
    std::printf("distance stepping: %llu vs %llu samples\n", (unsigned long long)traced.samples,
                (unsigned long long)plain.samples);
}

INSTANTIATE_TEST_SUITE_P(Modes, Determinism, ::testing::Values(Mode::Surface, Mode::Volume),
                         [](const auto& info) { return std::string(name(info.param)); });

}  // namespace
}  // namespace curvflow::render
