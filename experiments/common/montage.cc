// SPDX-License-Identifier: Apache-2.0
#include "experiments/common/montage.h"

#include <algorithm>
#include <array>

#include "curvature/util/error.h"

namespace curvflow::experiments {

namespace {

/// 3x5 glyphs, one row per 3-bit mask, top row first.
std::array<unsigned char, 5> glyph(char c) {
    switch (c) {
        case '0': return {7, 5, 5, 5, 7};
        case '1': return {2, 6, 2, 2, 7};
        case '2': return {7, 1, 7, 4, 7};
        case '3': return {7, 1, 7, 1, 7};
        case '4': return {5, 5, 7, 1, 1};
        case '5': return {7, 4, 7, 1, 7};
        case '6': return {7, 4, 7, 5, 7};
        case '7': return {7, 1, 1, 2, 2};
        case '8': return {7, 5, 7, 5, 7};
        case '9': return {7, 5, 7, 1, 7};
        case '.': return {0, 0, 0, 0, 2};
        case '-': return {0, 0, 7, 0, 0};
        case ' ': return {0, 0, 0, 0, 0};
        default: return {7, 7, 7, 7, 7};
    }
}

void drawLabel(render::Image& img, int x0, int y0, const std::string& text, int scale) {
    const int r = img.channelIndex("R"), g = img.channelIndex("G"), b = img.channelIndex("B");
    // a white box behind black text keeps the label readable on any frame
    const int w = static_cast<int>(text.size()) * 4 * scale + scale, h = 7 * scale;
    for (int y = y0; y < std::min(img.height(), y0 + h); ++y)
        for (int x = x0; x < std::min(img.width(), x0 + w); ++x)
            img.at(r, x, y) = img.at(g, x, y) = img.at(b, x, y) = 1.0f;
    for (std::size_t i = 0; i < text.size(); ++i) {
        const auto rows = glyph(text[i]);
        for (int gy = 0; gy < 5; ++gy)
            for (int gx = 0; gx < 3; ++gx) {
                if (!((rows[gy] >> (2 - gx)) & 1)) continue;
                for (int sy = 0; sy < scale; ++sy)
                    for (int sx = 0; sx < scale; ++sx) {
                        const int x = x0 + scale + (static_cast<int>(i) * 4 + gx) * scale + sx;
                        const int y = y0 + scale + gy * scale + sy;
                        if (x < img.width() && y < img.height())
                            img.at(r, x, y) = img.at(g, x, y) = img.at(b, x, y) = 0.0f;
                    }
            }
    }
}

}  // namespace

render::Image montage(const std::vector<render::Image>& frames, int columns,
                      const std::vector<std::string>& labels, int gap) {
    CF_CHECK(ConfigError, !frames.empty(), "montage: no frames");
    CF_CHECK(ConfigError, columns >= 1 && gap >= 0, "montage: bad layout");
    int cellW = 0, cellH = 0;
    for (const auto& f : frames) {
        for (const char* c : {"R", "G", "B", "A"})
            CF_CHECK(ConfigError, f.hasChannel(c), "montage: a frame has no channel ", c);
        cellW = std::max(cellW, f.width());
        cellH = std::max(cellH, f.height());
    }
    const int n = static_cast<int>(frames.size());
    const int cols = std::min(columns, n), rows = (n + cols - 1) / cols;
    render::Image out(cols * cellW + (cols + 1) * gap, rows * cellH + (rows + 1) * gap,
                      {"R", "G", "B", "A"});
    for (int c = 0; c < 4; ++c) std::fill(out.channel(c).begin(), out.channel(c).end(), 1.0f);
    for (int i = 0; i < n; ++i) {
        const render::Image& f = frames[i];
        const int ox = gap + (i % cols) * (cellW + gap), oy = gap + (i / cols) * (cellH + gap);
        const int fr = f.channelIndex("R"), fg = f.channelIndex("G"), fb = f.channelIndex("B"),
                  fa = f.channelIndex("A");
        for (int y = 0; y < f.height(); ++y)
            for (int x = 0; x < f.width(); ++x) {
                const float a = f.at(fa, x, y);  // premultiplied over white
                out.at(0, ox + x, oy + y) = f.at(fr, x, y) + (1.0f - a);
                out.at(1, ox + x, oy + y) = f.at(fg, x, y) + (1.0f - a);
                out.at(2, ox + x, oy + y) = f.at(fb, x, y) + (1.0f - a);
            }
        if (i < static_cast<int>(labels.size()) && !labels[i].empty())
            drawLabel(out, ox + 2, oy + 2, labels[i], std::max(1, cellH / 128));
    }
    return out;
}

}  // namespace curvflow::experiments
