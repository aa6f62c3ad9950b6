// SPDX-License-Identifier: Apache-2.0
#include "render/image.h"

#include <algorithm>
#include <set>

#include "curvature/util/error.h"

namespace curvflow::render {

Image::Image(int width, int height, std::vector<std::string> channelNames)
    : mWidth(width), mHeight(height), mNames(std::move(channelNames)) {
    CF_CHECK(ConfigError, width >= 1 && height >= 1, "image size must be at least 1x1, got ",
             width, "x", height);
    std::set<std::string> seen;
    for (const std::string& n : mNames) {
        CF_CHECK(ConfigError, !n.empty(), "image channel names must not be empty");
        CF_CHECK(ConfigError, seen.insert(n).second, "image channel '", n,
                 "' is named twice [hint: list each AOV once]");
    }
    mData.assign(mNames.size(), std::vector<float>(std::size_t(width) * height, 0.0f));
}

int Image::channelIndex(std::string_view name) const {
    auto it = std::find(mNames.begin(), mNames.end(), name);
    return it == mNames.end() ? -1 : static_cast<int>(it - mNames.begin());
}

const std::vector<float>& Image::channel(std::string_view name) const {
    const int i = channelIndex(name);
    if (i < 0) {
        std::string all;
        for (const auto& n : mNames) all += (all.empty() ? "" : ",") + n;
        throw ConfigError(detail::concat("image has no channel '", name, "' (channels: ", all,
                                         ")"));
    }
    return mData[i];
}

std::vector<float>& Image::channel(std::string_view name) {
    return const_cast<std::vector<float>&>(static_cast<const Image&>(*this).channel(name));
}

}  // namespace curvflow::render
