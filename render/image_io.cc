// SPDX-License-Identifier: Apache-2.0
/// @file render/image_io.cc
/// @brief EXR and PNG writers (the only file that includes OpenEXR and libpng).
#include "render/image_io.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <ImfStandardAttributes.h>
#include <ImfStringAttribute.h>
#include <png.h>

#include <cmath>
#include <cstdio>
#include <memory>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"

namespace curvflow::render {

double linearToSrgb(double x) {
    x = x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x);
    return x <= 0.0031308 ? 12.92 * x : 1.055 * std::pow(x, 1.0 / 2.4) - 0.055;
}

void writeExr(const std::filesystem::path& path, const Image& image,
              const ImageMetadata& metadata) {
    CF_CHECK(IoError, image.channelCount() > 0, "cannot write '", path.string(),
             "': the image has no channels");
    writeAtomically(path, [&](const std::filesystem::path& tmp) {
        try {
            Imf::Header header(image.width(), image.height());
            header.compression() = Imf::ZIP_COMPRESSION;
            for (const auto& [key, value] : metadata) {
                header.insert(key, Imf::StringAttribute(value));
            }
            Imf::FrameBuffer fb;
            for (int c = 0; c < image.channelCount(); ++c) {
                const std::string& n = image.channelNames()[c];
                header.channels().insert(n, Imf::Channel(Imf::FLOAT));
                const float* base = image.channel(c).data();
                fb.insert(n, Imf::Slice(Imf::FLOAT, (char*)base, sizeof(float),
                                        sizeof(float) * image.width()));
            }
            Imf::OutputFile file(tmp.string().c_str(), header);
            file.setFrameBuffer(fb);
            file.writePixels(image.height());
        } catch (const std::exception& e) {
            throw IoError("writing EXR '" + path.string() + "': " + e.what());
        }
    });
}

Image readExr(const std::filesystem::path& path, ImageMetadata* metadata) {
    try {
        Imf::InputFile file(path.string().c_str());
        const Imf::Header& h = file.header();
        const Imath::Box2i dw = h.dataWindow();
        const int w = dw.max.x - dw.min.x + 1, ht = dw.max.y - dw.min.y + 1;
        std::vector<std::string> names;
        for (auto it = h.channels().begin(); it != h.channels().end(); ++it) {
            names.push_back(it.name());
        }
        // Keep R, G, B, A first (EXR stores channels sorted by name).
        std::vector<std::string> ordered;
        for (const char* n : {"R", "G", "B", "A"}) {
            for (const auto& x : names) {
                if (x == n) ordered.push_back(x);
            }
        }
        for (const auto& x : names) {
            if (x != "R" && x != "G" && x != "B" && x != "A") ordered.push_back(x);
        }
        Image image(w, ht, ordered);
        Imf::FrameBuffer fb;
        for (int c = 0; c < image.channelCount(); ++c) {
            float* base = image.channel(c).data() - (dw.min.x + dw.min.y * w);
            fb.insert(image.channelNames()[c],
                      Imf::Slice(Imf::FLOAT, (char*)base, sizeof(float), sizeof(float) * w));
        }
        file.setFrameBuffer(fb);
        file.readPixels(dw.min.y, dw.max.y);
        if (metadata) {
            metadata->clear();
            for (auto it = h.begin(); it != h.end(); ++it) {
                if (const auto* s = dynamic_cast<const Imf::StringAttribute*>(&it.attribute())) {
                    (*metadata)[it.name()] = s->value();
                }
            }
        }
        return image;
    } catch (const Error&) {
        throw;
    } catch (const std::exception& e) {
        throw IoError("reading EXR '" + path.string() + "': " + e.what());
    }
}

void writePng(const std::filesystem::path& path, const Image& image,
              const std::optional<Eigen::Vector3d>& background) {
    const std::vector<float>& R = image.channel("R");
    const std::vector<float>& G = image.channel("G");
    const std::vector<float>& B = image.channel("B");
    const std::vector<float>& A = image.channel("A");
    const int w = image.width(), h = image.height();
    const int comps = background ? 3 : 4;
    std::vector<unsigned char> pixels(std::size_t(w) * h * comps);
    for (std::size_t i = 0; i < std::size_t(w) * h; ++i) {
        const double a = std::clamp<double>(A[i], 0.0, 1.0);
        double rgb[3] = {R[i], G[i], B[i]};
        for (int k = 0; k < 3; ++k) {
            if (background) {
                rgb[k] += (1.0 - a) * (*background)[k];  // premultiplied over background
            } else if (a > 0.0) {
                rgb[k] /= a;  // straight alpha for PNG
            }
            pixels[i * comps + k] =
                static_cast<unsigned char>(std::lround(255.0 * linearToSrgb(rgb[k])));
        }
        if (!background) pixels[i * comps + 3] = static_cast<unsigned char>(std::lround(255.0 * a));
    }
    writeAtomically(path, [&](const std::filesystem::path& tmp) {
        std::FILE* fp = std::fopen(tmp.string().c_str(), "wb");
        CF_CHECK(IoError, fp != nullptr, "cannot open '", tmp.string(), "' for writing");
        png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
        png_infop info = png ? png_create_info_struct(png) : nullptr;
        if (!png || !info || setjmp(png_jmpbuf(png))) {
            png_destroy_write_struct(&png, &info);
            std::fclose(fp);
            throw IoError("libpng failed writing '" + path.string() + "'");
        }
        png_init_io(png, fp);
        png_set_IHDR(png, info, w, h, 8, comps == 3 ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_RGBA,
                     PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
        png_set_sRGB(png, info, PNG_sRGB_INTENT_PERCEPTUAL);
        png_write_info(png, info);
        for (int y = 0; y < h; ++y) {
            png_write_row(png, pixels.data() + std::size_t(y) * w * comps);
        }
        png_write_end(png, nullptr);
        png_destroy_write_struct(&png, &info);
        CF_CHECK(IoError, std::fclose(fp) == 0, "closing '", tmp.string(), "' failed");
    });
}

}  // namespace curvflow::render
