// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/render_cmd.cc
/// @brief `curvflow render`: one frame of any input through the curvature raycaster, to an EXR
/// with AOVs and metadata (+ an sRGB PNG preview), and manifest.json beside it.
#include <cmath>
#include <cstdio>
#include <iostream>

#include "curvature/measure.h"
#include "curvature/util/error.h"
#include "experiments/cli/commands.h"
#include "experiments/common/option_groups.h"
#include "render/image_io.h"
#include "render/render.h"

namespace curvflow::experiments {

namespace fs = std::filesystem;

namespace {

struct RenderOptions {
    InputOptions input;
    FrameOptions frame;
    OutputOptions output;
    std::string mode = "surface";
    std::string color, tf, preset;
    std::string range;            // "lo,hi" for --color; empty: from a preview
    double scale = 0.0;           // preset curvature scale; 0: from a preview
    double thicknessVoxels = 1.0;
    std::string colormap = "auto";
    std::string aov;
    double stepVoxels = 0.5, refStepVoxels = 1.0, opacityCutoff = 0.99;
    int tileSize = 16;
    std::string png, pixel;
};

std::vector<std::string> splitList(const std::string& s) {
    std::vector<std::string> out;
    std::string cur;
    for (char c : s) {
        if (c == ',') {
            if (!cur.empty()) out.push_back(cur);
            cur.clear();
        } else if (c != ' ') {
            cur += c;
        }
    }
    if (!cur.empty()) out.push_back(cur);
    return out;
}

std::pair<double, double> parseRange(const std::string& s) {
    const std::vector<std::string> p = splitList(s);
    CF_CHECK(ConfigError, p.size() == 2, "--range must be lo,hi, got '", s, "'");
    try {
        return {std::stod(p[0]), std::stod(p[1])};
    } catch (const std::exception&) {
        throw ConfigError("--range must be two numbers lo,hi, got '" + s + "'");
    }
}

/// The measure a preset saturates on, for its automatic scale.
curvature::Measure presetMeasure(const std::string& preset) {
    if (preset == "k1" || preset == "k2" || preset == "mean" || preset == "total" ||
        preset == "flowline" || preset == "curvedness") {
        return curvature::parseMeasure(preset);
    }
    if (preset == "gauss") return curvature::Measure::Gauss;
    return curvature::Measure::Curvedness;
}

void checkOptions(const RenderOptions& o) {
    CF_CHECK(ConfigError, !o.output.out.empty() || !o.pixel.empty(),
             "--out FILE.exr is required [hint: or --pixel X,Y to only trace one pixel]");
    const int colourChoices = !o.color.empty() + !o.tf.empty() + !o.preset.empty();
    CF_CHECK(ConfigError, colourChoices <= 1, "give at most one of --color, --tf, --preset");
    CF_CHECK(ConfigError, !(o.frame.fovDegrees > 0.0 && o.frame.orthoWidth > 0.0),
             "give one of --fov-degrees and --ortho-width, not both");
}

/// Everything of the frame but its transfer function.
render::RenderSettings frameSettings(const RenderOptions& o, const openvdb::FloatGrid& grid,
                                     const GlobalOptions& global) {
    render::RenderSettings s;
    s.mode = render::parseMode(o.mode);
    s.iso = o.input.iso;
    s.filters = o.frame.filterSet();
    s.inside = curvature::parseInside(o.input.inside);
    s.shading = o.frame.shadingMode();
    s.stepVoxels = o.stepVoxels;
    s.refineVoxels = std::min(s.refineVoxels, o.stepVoxels);
    s.refStepVoxels = o.refStepVoxels;
    s.opacityCutoff = o.opacityCutoff;
    s.tileSize = o.tileSize;
    s.threads = global.effectiveThreads();
    s.aovs = splitList(o.aov);
    render::aovChannelNames(s.aovs);  // validate early
    s.camera = o.frame.camera(grid);  // --eye/--target, or a view of the whole grid
    return s;
}

/// --tf, a preset (default: total) or --color, with the scale or range they leave open taken
/// from a preview of `grid`.
render::TransferFunction transferFunction(const RenderOptions& o, const openvdb::FloatGrid& grid,
                                          const render::RenderSettings& s, Manifest& manifest) {
    if (!o.tf.empty()) {
        manifest.addInput(o.tf, "transfer function");
        return render::TransferFunction::fromJsonFile(o.tf);
    }
    const std::string preset = o.preset.empty() && o.color.empty() ? "total" : o.preset;
    if (!preset.empty()) {
        double scale = o.scale;
        if (!(scale > 0.0)) {
            const auto r = render::visibleRange(grid, s, presetMeasure(preset));
            // Margin above the 98th percentile: no contour line sits on the extremes.
            scale = 1.25 * std::max(std::abs(r.first), std::abs(r.second));
            if (preset == "gauss") scale = std::sqrt(scale);
            if (!(scale > 0.0)) scale = 1.0 / grid.voxelSize()[0];
        }
        manifest.setParameter("preset_scale", scale);
        return render::TransferFunction::preset(preset, scale, o.thicknessVoxels);
    }
    const curvature::Measure m = curvature::parseMeasure(o.color);
    std::pair<double, double> range;
    if (!o.range.empty()) {
        range = parseRange(o.range);
    } else {
        range = render::visibleRange(grid, s, m);
        if (range.first < 0.0 && range.second > 0.0) {  // signed: symmetric about 0
            const double a = std::max(-range.first, range.second);
            range = {-a, a};
        }
        if (!(range.second > range.first)) range.second = range.first + 1.0;
    }
    manifest.setParameter("color_range", {range.first, range.second});
    return render::TransferFunction::colorBy(m, range.first, range.second, o.colormap);
}

/// --pixel X,Y: the per-sample trace of one pixel and its channels on stdout.
void tracePixel(const RenderOptions& o, const openvdb::FloatGrid& grid,
                const render::RenderSettings& s) {
    const std::vector<std::string> p = splitList(o.pixel);
    CF_CHECK(ConfigError, p.size() == 2, "--pixel must be X,Y, got '", o.pixel, "'");
    int x = 0, y = 0;
    try {
        x = std::stoi(p[0]);
        y = std::stoi(p[1]);
    } catch (const std::exception&) {
        throw ConfigError("--pixel must be two integers X,Y, got '" + o.pixel + "'");
    }
    std::vector<float> px;
    const auto trace = render::tracePixel(grid, s, x, y, &px);
    std::cout << "pixel " << x << "," << y << " (" << s.camera.describe() << ")\n"
              << render::formatTrace(trace) << "channels:";
    const auto names = render::aovChannelNames(s.aovs);
    for (std::size_t i = 0; i < px.size(); ++i) {
        std::cout << " " << (i < 4 ? std::string(1, "RGBA"[i]) : names[i - 4]) << "=" << px[i];
    }
    std::cout << "\n";
}

/// The frame, to the EXR (+ the PNG preview), its counters in manifest.json.
void renderAndWrite(const RenderOptions& o, const LoadedInput& in,
                    const render::RenderSettings& s, Manifest& manifest,
                    const GlobalOptions& global) {
    const openvdb::FloatGrid& grid = *in.grid;
    TerminalProgress progress(global.quiet);
    render::RenderStats stats;
    const render::Image image =
        manifest.phase("render", [&] { return render::render(grid, s, &stats, &progress); });
    const fs::path out = o.output.path();
    const fs::path dir = out.parent_path().empty() ? fs::path(".") : out.parent_path();
    makeOutputDir(dir);
    render::ImageMetadata meta = render::renderMetadata(grid, s, &stats);
    meta["curvflow.input"] = in.description;
    manifest.phase("write", [&] {
        render::writeExr(out, image, meta);
        manifest.addOutput(out);
        if (!o.png.empty()) {
            render::writePng(o.png, image);
            manifest.addOutput(o.png);
        }
        return 0;
    });
    auto& r = manifest.results();
    r["seconds"] = stats.seconds;
    r["rays"] = stats.rays;
    r["hits"] = stats.hits;
    r["samples"] = stats.samples;
    r["refine_probes"] = stats.refineProbes;
    r["shade_probes"] = stats.shadeProbes;
    r["early_terminations"] = stats.earlyTerminations;
    r["outside_band"] = stats.outsideBand;
    r["length_marched_world"] = stats.lengthMarchedWorld;
    r["length_skipped_world"] = stats.lengthSkippedWorld;
    r["samples_per_second"] = stats.samplesPerSecond();
    r["transfer"] = nlohmann::json::parse(s.transfer.toJson());
    r["camera"] = s.camera.describe();
    manifest.setStatus("ok");
    // One manifest per image, so renders sharing a folder keep theirs
    // (<stem>.manifest.json), and manifest.json as the folder's latest render.
    manifest.write(dir, out.stem().string() + ".manifest.json");
    manifest.write(dir);
    if (!global.quiet) {
        std::fprintf(stderr, "render: %dx%d %s in %.3f s, %llu samples (%.1f M/s), %llu hits, "
                     "skipped %.0f%% of the ray length -> %s\n",
                     image.width(), image.height(), o.mode.c_str(), stats.seconds,
                     (unsigned long long)stats.samples, stats.samplesPerSecond() * 1e-6,
                     (unsigned long long)stats.hits,
                     100.0 * stats.lengthSkippedWorld /
                         std::max(1e-300, stats.lengthSkippedWorld + stats.lengthMarchedWorld),
                     o.output.out.c_str());
    }
}

int runRender(const RenderOptions& o, const CLI::App& app, const GlobalOptions& global) {
    checkOptions(o);
    Manifest manifest("render", global);
    manifest.recordOptions(app);
    const LoadedInput in = o.input.load(manifest, "input");
    render::RenderSettings s = frameSettings(o, *in.grid, global);
    s.transfer = transferFunction(o, *in.grid, s, manifest);
    if (!o.pixel.empty()) {
        tracePixel(o, *in.grid, s);
        if (o.output.out.empty()) return kExitOk;
    }
    renderAndWrite(o, in, s, manifest, global);
    return kExitOk;
}

}  // namespace

Command addRenderCommand(CLI::App& parent, const GlobalOptions& global) {
    CLI::App* app = parent.add_subcommand(
        "render", "raycast one frame (surface or volume mode, curvature transfer functions) to "
                  "the EXR --out, with <stem>.manifest.json and manifest.json beside it");
    app->option_defaults()->always_capture_default();
    auto o = std::make_shared<RenderOptions>();
    o->input.add(*app, InputOptions::Spec().inputRequired().voxels(128).iso(0.0).inside("lower"));
    app->add_option("--mode", o->mode, "surface | volume (the default opacity ramp of volume "
                                       "mode is centred on --iso)");
    app->add_option("--color", o->color, "colour by this measure (k1, k2, mean, gauss, total, ...)");
    app->add_option("--tf", o->tf, "transfer function JSON file (docs/render.md)");
    app->add_option("--preset", o->preset,
                    "transfer-function preset: k1 k2 mean gauss total flowline curvedness k1k2 "
                    "contours k1k2-contours npr total-contours (default: total)");
    app->add_option("--range", o->range, "lo,hi of the --color colormap (default: from a preview)");
    app->add_option("--colormap", o->colormap, "diverging | viridis | gray | auto");
    app->add_option("--scale", o->scale,
                    "curvature (1/world units) saturating a preset (default: from a preview)");
    app->add_option("--thickness-voxels", o->thicknessVoxels,
                    "contour thickness T of Eq. 5 in voxels (contour presets)");
    o->frame.add(*app, FrameOptions::Spec()
                           .size("512x512")
                           .explicitCamera()
                           .up("0,1,0")
                           .fixedView("0.6,0.5,1.0")
                           .filters()
                           .shading());
    app->add_option("--aov", o->aov,
                    "extra EXR channels: depth and measure names (k1,k2,mean,gauss,total,...)");
    app->add_option("--step-voxels", o->stepVoxels, "sample spacing along rays (voxels)");
    app->add_option("--ref-step-voxels", o->refStepVoxels,
                    "length the transfer-function opacities are defined for (voxels)");
    app->add_option("--opacity-cutoff", o->opacityCutoff, "early ray termination (volume mode)");
    app->add_option("--tile-size", o->tileSize, "pixels per tile edge");
    o->output.add(*app, OutputOptions::Spec());
    app->add_option("--png", o->png, "8-bit sRGB PNG preview");
    app->add_option("--pixel", o->pixel, "print the per-sample trace of pixel X,Y");
    return {app, [o, app, &global]() -> int { return runRender(*o, *app, global); }};
}

}  // namespace curvflow::experiments
