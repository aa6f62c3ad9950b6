// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/experiment_uncertainty.cc
/// @brief `curvflow experiment uncertainty`: flowline curvature as a measure of isosurface
/// uncertainty across an isovalue sweep (paper Sec. 7, Fig. 11). Each isovalue is rendered as
/// a pseudo-isosurface (a narrow Levoy opacity ramp) with flowline curvature colour-mapped
/// through one colour table common to all, from one camera; per isovalue the surface area,
/// mean / 95th-percentile flowline curvature and the area fraction above a threshold.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "curvature/measure.h"
#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "experiments/cli/commands.h"
#include "experiments/common/isosurface_stats.h"
#include "experiments/common/montage.h"
#include "experiments/common/option_groups.h"
#include "experiments/common/options.h"
#include "render/image_io.h"
#include "render/render.h"

namespace curvflow::experiments {

namespace fs = std::filesystem;

namespace {

struct UncertaintyOptions {
    InputOptions input;  // --input empty: the head CT from scripts/fetch-data
    FrameOptions frame;  // --color-max 0: the median over the sweep of the 95th percentiles
    OutputOptions output;
    std::string isovalues = "250:700:6";
    double threshold = 0.0;  // 1/world; 0: half the largest p95 over the sweep
    double widthVoxels = 1.0;
    double stepVoxels = 0.5;
    int columns = 3;
};

std::vector<double> parseIsovalues(const std::string& s) {
    double a = 0, b = 0;
    int n = 0;
    char c1 = 0, c2 = 0, extra = 0;
    std::istringstream in(s);
    in >> a >> c1 >> b >> c2 >> n;
    CF_CHECK(ConfigError, in && !(in >> extra) && c1 == ':' && c2 == ':' && n >= 1 && n <= 1000 &&
                              std::isfinite(a) && std::isfinite(b) && (n == 1 || a != b),
             "--isovalues '", s, "': expected a:b:n with 1 <= n <= 1000");
    std::vector<double> v(n);
    for (int i = 0; i < n; ++i) v[i] = (n == 1) ? a : a + (b - a) * i / (n - 1);
    return v;
}

fs::path defaultHeadCt() {
    const fs::path src(CURVFLOW_SOURCE_DIR);
    const fs::path ct = src / ".cache" / "data" / "ct-head.nrrd";
    if (!fs::exists(ct)) {
        std::cerr << "curvflow: fetching the head CT (scripts/fetch-data ct)\n";
        const std::string cmd = "python3 '" + (src / "scripts" / "fetch-data").string() + "' ct";
        CF_CHECK(IoError, std::system(cmd.c_str()) == 0 && fs::exists(ct),
                 "could not fetch the head CT with scripts/fetch-data; pass --input FILE");
    }
    return ct;
}

std::string csvText(const std::vector<IsosurfaceStats>& stats, const std::vector<double>& seconds) {
    std::ostringstream o;
    o << std::setprecision(10)
      << "isovalue,area,flowline_mean,flowline_p95,fraction_above,mean_curvature_mean,samples,"
         "outside_band,render_seconds\n";
    for (std::size_t i = 0; i < stats.size(); ++i) {
        const auto& s = stats[i];
        o << s.isovalue << ',' << s.area << ',' << s.flowlineMean << ',' << s.flowlineP95 << ','
          << s.fractionAbove << ',' << s.meanCurvatureMean << ',' << s.samples << ','
          << s.outsideBand << ',' << seconds[i] << '\n';
    }
    return o.str();
}

/// The sweep's statistics, and the colour-map top and threshold they choose when not given.
struct Measured {
    std::vector<IsosurfaceStats> stats;
    double kmax = 1.0, threshold = 1.0;
};

/// Area and flowline curvature of every isosurface; a second pass when the threshold for
/// the fraction above is chosen from the first.
Measured measureSweep(const UncertaintyOptions& o, const openvdb::FloatGrid& volume,
                      const std::vector<double>& iso, const std::string& input,
                      Manifest& manifest) {
    IsosurfaceStatsOptions so;
    so.inside = curvature::parseInside(o.input.inside);
    so.filters = o.frame.filters;
    Measured m;
    m.stats = manifest.phase("measure", [&] { return measureIsosurfaces(volume, iso, so); });
    std::vector<double> p95;
    double totalArea = 0;
    for (const auto& s : m.stats) {
        p95.push_back(s.flowlineP95);
        totalArea += s.area;
    }
    CF_CHECK(ConfigError, totalArea > 0, input, ": no isosurface found for --isovalues ",
             o.isovalues, " (values outside the data?)");
    std::sort(p95.begin(), p95.end());
    const double p95Max = p95.back();
    // straight flowlines everywhere (p95 = 0) still need a colormap range
    m.kmax = o.frame.colorMax > 0        ? o.frame.colorMax
             : p95[p95.size() / 2] > 0   ? p95[p95.size() / 2]
             : p95Max > 0                ? p95Max
                                         : 1.0;
    m.threshold = o.threshold > 0 ? o.threshold : (p95Max > 0 ? 0.5 * p95Max : 1.0);
    manifest.setParameter("threshold_used", m.threshold);
    manifest.setParameter("colormap_max_flowline", m.kmax);
    if (m.threshold != so.flowlineThreshold) {  // second pass only for the fraction above
        so.flowlineThreshold = m.threshold;
        m.stats = manifest.phase("measure", [&] { return measureIsosurfaces(volume, iso, so); });
    }
    return m;
}

/// One frame per isovalue, from one camera through one colour table: frames/NNN.exr, .png.
std::vector<render::Image> renderFrames(const UncertaintyOptions& o,
                                        const openvdb::FloatGrid& volume,
                                        const std::vector<double>& iso, double kmax,
                                        std::vector<double>& seconds, Manifest& manifest,
                                        const GlobalOptions& global) {
    render::RenderSettings rs;
    rs.camera = o.frame.camera(volume);
    rs.mode = render::Mode::Volume;
    rs.filters = o.frame.filterSet();
    rs.inside = curvature::parseInside(o.input.inside);
    rs.shading = render::Shading::Phong;
    rs.stepVoxels = o.stepVoxels;
    rs.aovs = {"flowline", "gradmag"};
    rs.threads = global.effectiveThreads();
    const render::TransferFunction colour =
        render::TransferFunction::colorBy(curvature::Measure::Flowline, 0.0, kmax, "sequential");

    const fs::path framesDir = o.output.path() / "frames";
    makeOutputDir(framesDir);
    std::vector<render::Image> frames;
    TerminalProgress progress(global.quiet);
    progress.begin("uncertainty", static_cast<std::int64_t>(iso.size()));
    for (std::size_t i = 0; i < iso.size(); ++i) {
        render::Stage ramp;
        ramp.kind = render::Stage::Kind::LevoyOpacity;
        ramp.iso = iso[i];
        ramp.widthVoxels = o.widthVoxels;
        ramp.alphaMax = 1.0;
        rs.transfer = colour;
        rs.transfer.addOpacity(ramp);
        rs.iso = iso[i];
        render::RenderStats rstats;
        const render::Image img =
            manifest.phase("render", [&] { return render::render(volume, rs, &rstats); });
        seconds.push_back(rstats.seconds);
        std::ostringstream name;
        name << std::setw(3) << std::setfill('0') << i;
        render::writeExr(framesDir / (name.str() + ".exr"), img, render::renderMetadata(volume, rs, &rstats));
        render::writePng(framesDir / (name.str() + ".png"), img);
        manifest.addOutput(framesDir / (name.str() + ".exr"));
        frames.push_back(img);
        progress.advance();
    }
    progress.end();
    return frames;
}

/// report.txt: the sweep's table and its least uncertain isovalue (the least mean flowline
/// curvature). @return the report's text
std::string writeReport(const UncertaintyOptions& o, const std::string& description,
                        const std::vector<double>& iso, const Measured& m, std::size_t best,
                        bool charts) {
    const fs::path outDir = o.output.path();
    std::ostringstream rep;
    rep << std::setprecision(4) << "curvflow experiment uncertainty\n"
        << "  input      " << description << "\n"
        << "  isovalues  " << o.isovalues << " (" << iso.size() << "), flowline colormap 0.."
        << m.kmax << " 1/world, threshold " << m.threshold << "\n"
        << "  isovalue   area        mean kf     p95 kf      above\n";
    for (const auto& s : m.stats) {
        rep << "  " << std::left << std::setw(10) << s.isovalue << " " << std::setw(11) << s.area
            << " " << std::setw(11) << s.flowlineMean << " " << std::setw(11) << s.flowlineP95
            << " " << s.fractionAbove << std::right << "\n";
    }
    rep << "  least uncertain isovalue: " << m.stats[best].isovalue << " (mean flowline curvature "
        << m.stats[best].flowlineMean << ")\n"
        << "  montage    " << (outDir / "montage.png").string() << "\n"
        << "  table      " << (outDir / "isovalues.csv").string() << "\n"
        << "  charts     " << (charts ? (outDir / "uncertainty.png").string() : std::string("(not made)"))
        << "\n";
    writeFileAtomically(outDir / "report.txt", rep.str());
    return rep.str();
}

int runUncertainty(const UncertaintyOptions& o, const CLI::App& app, const GlobalOptions& global) {
    Manifest manifest("experiment uncertainty", global);
    manifest.recordOptions(app);
    const std::vector<double> iso = parseIsovalues(o.isovalues);
    o.frame.imageSize();
    o.frame.viewDirection();
    o.frame.upVector();
    curvature::parseInside(o.input.inside);
    CF_CHECK(ConfigError, o.widthVoxels > 0 && o.stepVoxels > 0, "--width and --step must be > 0");

    const std::string input = o.input.input.empty() ? defaultHeadCt().string() : o.input.input;
    const LoadedInput in = o.input.load(manifest, "volume", input);
    const Measured m = measureSweep(o, *in.grid, iso, input, manifest);
    std::vector<double> seconds;
    const std::vector<render::Image> frames =
        renderFrames(o, *in.grid, iso, m.kmax, seconds, manifest, global);

    const fs::path outDir = o.output.path();
    std::vector<std::string> labels;
    for (double v : iso) {
        std::ostringstream label;
        label << v;
        labels.push_back(label.str());
    }
    render::writePng(outDir / "montage.png", montage(frames, o.columns, labels), std::nullopt);
    writeFileAtomically(outDir / "isovalues.csv", csvText(m.stats, seconds));
    const bool charts = runPlot("uncertainty", outDir / "isovalues.csv", outDir);
    std::size_t best = 0;
    for (std::size_t i = 1; i < m.stats.size(); ++i)
        if (m.stats[i].area > 0 &&
            (m.stats[best].area == 0 || m.stats[i].flowlineMean < m.stats[best].flowlineMean))
            best = i;
    const std::string report = writeReport(o, in.description, iso, m, best, charts);

    manifest.results()["least_uncertain_isovalue"] = m.stats[best].isovalue;
    manifest.results()["threshold"] = m.threshold;
    manifest.addOutput(outDir / "isovalues.csv");
    manifest.addOutput(outDir / "montage.png");
    manifest.setStatus("ok");
    manifest.write(outDir);
    if (!global.quiet) std::cout << report;
    return kExitOk;
}

}  // namespace

Command addUncertaintyExperiment(CLI::App& experiment, const GlobalOptions& global) {
    auto o = std::make_shared<UncertaintyOptions>();
    CLI::App* app = experiment.add_subcommand(
        "uncertainty", "flowline-curvature uncertainty across an isovalue sweep (Fig. 11) of a "
                       "scalar volume (without --input: the head CT, fetched by "
                       "scripts/fetch-data); colour is flowline curvature, 0 .. --color-max "
                       "1/world (0: the median of the sweep's 95th percentiles)");
    app->option_defaults()->always_capture_default();
    o->input.add(*app, InputOptions::Spec().inside("higher"));
    app->add_option("--isovalues", o->isovalues, "sweep a:b:n (n isovalues from a to b)");
    o->frame.add(*app, FrameOptions::Spec()
                           .size("256x256")
                           .view("0,1,0.2")
                           .up("0,0,1")
                           .filters()
                           .colorMax(0.0));
    app->add_option("--threshold", o->threshold,
                    "flowline curvature (1/world) above which the surface counts as uncertain; "
                    "0: half the largest 95th percentile of the sweep");
    app->add_option("--width", o->widthVoxels, "opacity ramp half-width, voxels");
    app->add_option("--step", o->stepVoxels, "ray step, voxels");
    app->add_option("--columns", o->columns, "montage columns");
    o->output.add(*app, OutputOptions::Spec().out("out/uncertainty"));
    return {app, [o, app, &global] { return runUncertainty(*o, *app, global); }};
}

}  // namespace curvflow::experiments
