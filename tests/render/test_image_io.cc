// SPDX-License-Identifier: Apache-2.0
/// @file tests/render/test_image_io.cc
/// @brief EXR round trip of channel names, values and metadata; PNG preview written.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <unistd.h>
#include <fstream>

#include "curvature/util/error.h"
#include "render/image_io.h"
#include "render/render.h"
#include "tests/render/render_scenes.h"

namespace curvflow::render {
namespace {

std::filesystem::path tempDir() {
    auto d = std::filesystem::temp_directory_path() /
             ("curvflow_render_io_" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    return d;
}

TEST(ImageIo, ExrRoundTripKeepsChannelsValuesAndMetadata) {
    auto grid = test::quadraticSphere(1.0, 0.1, 1.3);
    RenderSettings s;
    s.camera = Camera::orthographic({0, 0, 3}, {0, 0, 0}, {0, 1, 0}, 2.6, {33, 21});
    s.filters = curvature::FilterSet::fromSpec("catmull-rom");
    s.aovs = {"depth", "k1", "k2", "mean", "gauss", "total", "gradmag", "value", "normal",
              "flowline", "kv"};
    s.transfer = TransferFunction::preset("mean", 2.0);
    RenderStats stats;
    const Image img = render(*grid, s, &stats);
    const ImageMetadata meta = renderMetadata(*grid, s, &stats);
    const auto dir = tempDir();
    writeExr(dir / "frame.exr", img, meta);
    writePng(dir / "frame.png", img);
    writePng(dir / "frame_rgba.png", img, std::nullopt);
    ImageMetadata back;
    const Image r = readExr(dir / "frame.exr", &back);
    EXPECT_EQ(r.width(), 33);
    EXPECT_EQ(r.height(), 21);
    auto sorted = [](std::vector<std::string> v) {
        std::sort(v.begin(), v.end());
        return v;
    };
    EXPECT_EQ(sorted(r.channelNames()), sorted(img.channelNames()));
    EXPECT_EQ(r.channelNames()[0], "R");
    EXPECT_EQ(r.channelNames()[3], "A");
    for (const std::string& n : img.channelNames()) {
        EXPECT_EQ(r.channel(n), img.channel(n)) << n;
    }
    for (const auto& [k, v] : meta) {
        ASSERT_TRUE(back.count(k)) << k;
        EXPECT_EQ(back.at(k), v) << k;
    }
    EXPECT_EQ(back.at("curvflow.filters"), s.filters.spec());
    EXPECT_NE(back.at("curvflow.transfer").find("diverging"), std::string::npos);
    EXPECT_TRUE(img.hasChannel("normal_x"));
    EXPECT_GT(std::filesystem::file_size(dir / "frame.png"), 100u);
    // Nothing half-written stays behind: only the three outputs are in the folder.
    int files = 0;
    for (const auto& e : std::filesystem::directory_iterator(dir)) files += e.is_regular_file();
    EXPECT_EQ(files, 3);
    EXPECT_THROW(readExr(dir / "missing.exr"), IoError);
    EXPECT_THROW(writeExr(dir / "no" / "such" / "dir.exr", img), IoError);
    std::filesystem::remove_all(dir);
}

TEST(ImageIo, UnknownAovThrows) {
    EXPECT_THROW(aovChannelNames({"k1", "sparkle"}), ConfigError);
    EXPECT_EQ(aovChannelNames({"depth", "normal"}),
              (std::vector<std::string>{"depth", "normal_x", "normal_y", "normal_z"}));
}

TEST(ImageIo, SrgbTransfer) {
    EXPECT_DOUBLE_EQ(linearToSrgb(0.0), 0.0);
    EXPECT_NEAR(linearToSrgb(1.0), 1.0, 1e-12);
    EXPECT_NEAR(linearToSrgb(0.5), 0.7353569830524495, 1e-9);
    EXPECT_DOUBLE_EQ(linearToSrgb(7.0), linearToSrgb(1.0));
}

}  // namespace
}  // namespace curvflow::render
