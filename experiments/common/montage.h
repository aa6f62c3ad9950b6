// SPDX-License-Identifier: Apache-2.0
/// @file experiments/common/montage.h
/// @brief Contact sheets of rendered frames (Fig. 10 / Fig. 11 style): frames side by side on
/// a white ground, each labelled with a number (iteration, isovalue) in a small bitmap font.
#pragma once

#include <string>
#include <vector>

#include "render/image.h"

namespace curvflow::experiments {

/// @brief Lay `frames` (R, G, B, A channels; any sizes) out in rows of `columns`, with `gap`
/// pixels between them, composited over white; `labels[i]` (digits, '.', '-', ' ', or
/// letters a-z drawn as blocks) is drawn at the top-left of frame i. Channels R, G, B, A.
/// @throw ConfigError for no frames, columns < 1, or a frame without RGBA
render::Image montage(const std::vector<render::Image>& frames, int columns,
                      const std::vector<std::string>& labels = {}, int gap = 4);

}  // namespace curvflow::experiments
