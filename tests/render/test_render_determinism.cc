// SPDX-License-Identifier: Apache-2.0
/// @file tests/render/test_render_determinism.cc
/// @brief Images are pure functions of the settings: thread count, tile size and empty-space
/// skipping change no bit; skipping takes strictly fewer samples; the pixel trace reproduces
/// the pixel.
#include <gtest/gtest.h>

#include <cstring>

#include "curvature/util/error.h"

#include "curvature/fields.h"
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

// Surface mode on a level set: samples whose footprint is all inactive read their sign from
// one voxel; the crossings, so every pixel, are those of probing every sample (with sphere
// tracing on and off), and a good share of the samples needs no probe.
TEST(InactiveCells, ReadingTheirSignChangesNoPixel) {
    auto grid = torus();
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    for (bool stepping : {true, false}) {
        SCOPED_TRACE(stepping ? "sphere tracing" : "every lattice point");
        RenderSettings s = settings(Mode::Surface);
        s.distanceStepping = stepping;
        RenderStats on, off;
        const Image fast = render(*grid, s, &on);
        s.skipInactiveCells = false;
        const Image full = render(*grid, s, &off);
        EXPECT_TRUE(identical(fast, full));
        EXPECT_EQ(on.samples, off.samples);
        EXPECT_EQ(on.hits, off.hits);
        EXPECT_GT(on.hits, 100u);
        EXPECT_EQ(off.inactiveCells, 0u);
        EXPECT_GT(on.inactiveCells, on.samples / 10);
        std::printf("%s: %llu of %llu samples in inactive cells\n",
                    stepping ? "sphere tracing" : "every lattice point",
                    (unsigned long long)on.inactiveCells, (unsigned long long)on.samples);
    }
    // Not a level set: every sample is probed.
    grid->setGridClass(openvdb::GRID_FOG_VOLUME);
    RenderStats st;
    render(*grid, settings(Mode::Surface), &st);
    EXPECT_EQ(st.inactiveCells, 0u);
}

// Volume mode on a dense Marschner-Lobb volume with a thin opacity shell over the value (as
// the teem-miter benchmark): skipping provably transparent cells changes no pixel, for a
// non-negative kernel and for one with negative lobes, and skips most samples.
TEST(TransparentCells, SkippingThemChangesNoPixel) {
    auto ml = curvature::sampleFieldOnBox(curvature::MarschnerLobb(), 25, Eigen::Vector3d(-1, -1, -1),
                                          Eigen::Vector3d(1, 1, 1));
    for (const char* set : {"bspline3", "catmull-rom"}) {
        SCOPED_TRACE(set);
        RenderSettings s;
        s.camera = Camera::perspective({4.0, 3.0, 2.5}, {0, 0, 0}, {0, 0, 1}, 30.0, {48, 40});
        s.mode = Mode::Volume;
        s.filters = curvature::FilterSet::fromSpec(set);
        s.inside = curvature::Inside::Higher;
        s.shading = Shading::Phong;
        s.aovs = {"depth", "mean"};
        s.transfer = TransferFunction::colorBy(curvature::Measure::Mean, -10, 10);
        std::vector<double> a(65);
        for (int i = 0; i < 65; ++i) {
            a[i] = 0.5 * std::max(0.0, 1.0 - std::abs(i / 64.0 - 0.5) / 0.05);
        }
        Stage o;
        o.kind = Stage::Kind::OpacityTable;
        o.table = Table::make1D({curvature::Measure::Value, 0.0, 1.0}, 65, 1, a);
        s.transfer.addOpacity(o);
        s.stepVoxels = 0.25;
        RenderStats on, off;
        const Image fast = render(*ml, s, &on);
        s.skipTransparentCells = false;
        const Image full = render(*ml, s, &off);
        EXPECT_TRUE(identical(fast, full));
        EXPECT_EQ(on.samples, off.samples);
        EXPECT_EQ(on.shadeProbes, off.shadeProbes);
        EXPECT_EQ(off.transparentCells, 0u);
        EXPECT_GT(on.transparentCells, on.samples / 4);
        double alpha = 0.0;
        for (float v : fast.channel("A")) alpha += v;
        EXPECT_GT(alpha, 100.0);
        std::printf("%s: %llu of %llu samples skipped as transparent cells\n", set,
                    (unsigned long long)on.transparentCells, (unsigned long long)on.samples);
    }
}

// Volume mode marches only active cells and clips rays to the active bounding box shrunk by
// the footprint (samples outside see inactive voxels: transparent). A far-away active voxel
// widens that box on three sides without adding anything visible: the image must not change.
TEST(VolumeMode, ClippingToTheFootprintBoxChangesNoPixel) {
    auto grid = torus();
    RenderSettings s = settings(Mode::Volume);
    s.camera = Camera::perspective({2.2, 0.4, 1.6}, {0, 0, 0}, {0, 0, 1}, 50.0, {61, 47});
    RenderStats tight, wide;
    const Image a = render(*grid, s, &tight);
    auto widened = grid->deepCopy();
    openvdb::CoordBBox box;
    grid->tree().evalActiveVoxelBoundingBox(box);
    widened->tree().setValueOn(box.max().offsetBy(12), 0.5f);
    widened->tree().setValueOn(box.min().offsetBy(-12), 0.5f);
    const Image b = render(*widened, s, &wide);
    EXPECT_TRUE(identical(a, b));
    EXPECT_GT(wide.lengthMarchedWorld, tight.lengthMarchedWorld);
    double alpha = 0.0;
    for (float v : a.channel("A")) alpha += v;
    EXPECT_GT(alpha, 100.0);
}

INSTANTIATE_TEST_SUITE_P(Modes, Determinism, ::testing::Values(Mode::Surface, Mode::Volume),
                         [](const auto& info) { return std::string(name(info.param)); });

}  // namespace
}  // namespace curvflow::render
