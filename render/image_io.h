// SPDX-License-Identifier: Apache-2.0
/// @file render/image_io.h
/// @brief OpenEXR (every channel as 32-bit float + string metadata) and an 8-bit sRGB PNG
/// preview. Both written atomically (curvature/util/atomic_file.h). The only place that
/// includes OpenEXR and libpng.
#pragma once

#include <Eigen/Core>

#include <filesystem>
#include <optional>

#include "render/image.h"

namespace curvflow::render {

/// @brief Write all channels of `image` as FLOAT channels (ZIP compression) with `metadata`
/// as string attributes. @throw IoError
void writeExr(const std::filesystem::path& path, const Image& image,
              const ImageMetadata& metadata = {});

/// @brief Read an EXR written by writeExr (any FLOAT/HALF channels; string attributes).
/// @param[out] metadata when non-null, receives the string attributes
/// @throw IoError
Image readExr(const std::filesystem::path& path, ImageMetadata* metadata = nullptr);

/// @brief 8-bit sRGB preview of R, G, B, A (premultiplied, linear). With `background` the
/// image is composited over that (linear) colour and written as RGB; without, it is written
/// as straight-alpha RGBA. @throw IoError, ConfigError when R, G, B or A is missing
void writePng(const std::filesystem::path& path, const Image& image,
              const std::optional<Eigen::Vector3d>& background = Eigen::Vector3d(1, 1, 1));

/// @brief Linear -> sRGB transfer (IEC 61966-2-1), input clamped to [0, 1].
double linearToSrgb(double linear);

}  // namespace curvflow::render
