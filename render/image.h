// SPDX-License-Identifier: Apache-2.0
/// @file render/image.h
/// @brief A frame of named float channels: premultiplied R, G, B, A first, then the AOVs a
/// render was asked for ("depth", "k1", "normal_x", ...), each width x height, row-major with
/// pixel (0, 0) at the top left (raster space, see camera.h).
#pragma once

#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace curvflow::render {

/// @brief String attributes stored beside the pixels (EXR header attributes).
using ImageMetadata = std::map<std::string, std::string>;

class Image {
public:
    Image() = default;
    /// @brief All channels zero. @throw ConfigError for an empty size or duplicate names
    Image(int width, int height, std::vector<std::string> channelNames);

    int width() const { return mWidth; }
    int height() const { return mHeight; }
    const std::vector<std::string>& channelNames() const { return mNames; }
    int channelCount() const { return static_cast<int>(mNames.size()); }
    /// @brief Index of a channel, or -1 when absent.
    int channelIndex(std::string_view name) const;
    bool hasChannel(std::string_view name) const { return channelIndex(name) >= 0; }
    /// @brief The width*height values of a channel (row-major). @throw ConfigError when absent
    const std::vector<float>& channel(std::string_view name) const;
    std::vector<float>& channel(std::string_view name);
    const std::vector<float>& channel(int index) const { return mData[index]; }
    std::vector<float>& channel(int index) { return mData[index]; }
    float& at(int channelIndex, int x, int y) { return mData[channelIndex][y * mWidth + x]; }
    float at(int channelIndex, int x, int y) const { return mData[channelIndex][y * mWidth + x]; }

private:
    int mWidth = 0, mHeight = 0;
    std::vector<std::string> mNames;
    std::vector<std::vector<float>> mData;
};

}  // namespace curvflow::render
