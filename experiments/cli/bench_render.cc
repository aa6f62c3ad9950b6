// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/bench_render.cc
/// @brief `curvflow bench render`: the raycaster against teem-miter (Teem's mite/hoover) on the
/// same Marschner-Lobb 41^3 NRRD, kernels, step, image size and transfer functions, in the
/// same run (volume mode); and surface mode on a level set of the head CT's bone surface.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "curvature/fields.h"
#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "curvature/util/timer.h"
#include "curvature/volume_io.h"
#include "experiments/cli/commands.h"
#include "experiments/common/option_groups.h"
#include "experiments/common/options.h"
#include "levelset/scenes.h"
#include "render/image_io.h"
#include "render/render.h"

namespace curvflow::experiments {

namespace fs = std::filesystem;
using curvature::Measure;

namespace {

struct BenchRenderOptions {
    OutputOptions output;
    FrameOptions frame;  // --size
    TimingOptions timing;
    double stepWorld = 0.005;
    std::string surfaceInput = ".cache/data/ct-head.nrrd";
    double surfaceIso = 300.0;
    std::vector<std::string> parts = {"volume", "surface"};  ///< which halves to run
};

constexpr int kTableNodes = 256;
constexpr double kMeanRange = 10.0;  // mean curvature colour table over [-10, 10] (1/world)

double opacityAt(double v) { return 0.5 * std::max(0.0, 1.0 - std::abs(v - 0.5) / 0.05); }
Eigen::Vector3d colorAt(double m) {
    const double t = std::clamp(m / (2 * kMeanRange), -0.5, 0.5);
    return {0.5 - t, 0.5 + t, 0.5};
}

/// The two transfer functions as mite nrrds ("A" over gage(scalar:v), "RGB" over mcurv).
void writeMiteTables(const fs::path& dir) {
    std::ostringstream a, c;
    a << "NRRD0004\ntype: float\ndimension: 2\nsizes: 1 " << kTableNodes
      << "\naxis mins: NaN 0\naxis maxs: NaN 1\nlabels: \"A\" \"gage(scalar:v)\"\nencoding: "
         "ascii\n\n";
    c << "NRRD0004\ntype: float\ndimension: 2\nsizes: 3 " << kTableNodes << "\naxis mins: NaN "
      << -kMeanRange << "\naxis maxs: NaN " << kMeanRange
      << "\nlabels: \"RGB\" \"gage(scalar:mcurv)\"\nencoding: ascii\n\n";
    a << std::setprecision(9);
    c << std::setprecision(9);
    for (int i = 0; i < kTableNodes; ++i) {
        a << opacityAt(double(i) / (kTableNodes - 1)) << "\n";
        const Eigen::Vector3d col =
            colorAt(-kMeanRange + 2 * kMeanRange * double(i) / (kTableNodes - 1));
        c << col[0] << " " << col[1] << " " << col[2] << "\n";
    }
    writeFileAtomically(dir / "txf-opacity.nrrd", a.str());
    writeFileAtomically(dir / "txf-mcurv.nrrd", c.str());
}

/// The same tables for curvflow (nodes at the same positions; bilinear = mite's linear).
render::TransferFunction curvflowTables() {
    std::vector<double> a, c;
    for (int i = 0; i < kTableNodes; ++i) {
        a.push_back(opacityAt(double(i) / (kTableNodes - 1)));
        const Eigen::Vector3d col =
            colorAt(-kMeanRange + 2 * kMeanRange * double(i) / (kTableNodes - 1));
        for (int k = 0; k < 3; ++k) c.push_back(col[k]);
    }
    render::TransferFunction tf;
    render::Stage cs;
    cs.table = render::Table::make1D({Measure::Mean, -kMeanRange, kMeanRange}, kTableNodes, 3, c);
    tf.addColor(cs);
    render::Stage os;
    os.kind = render::Stage::Kind::OpacityTable;
    os.table = render::Table::make1D({Measure::Value, 0.0, 1.0}, kTableNodes, 1, a);
    tf.addOpacity(os);
    return tf;
}

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
}

/// Render `repeats` times; the median time, the last image and its counters.
double timedRender(const openvdb::FloatGrid& grid, const render::RenderSettings& s, int repeats,
                   render::Image& img, render::RenderStats& st) {
    std::vector<double> secs;
    for (int r = 0; r < repeats; ++r) {
        img = render::render(grid, s, &st);
        secs.push_back(st.seconds);
    }
    return median(secs);
}

/// Volume mode: Marschner-Lobb 41^3 through the same tables, curvflow on 1 and 2 threads
/// and teem-miter (when installed and not --no-teem) on 1.
nlohmann::json benchVolumeMode(const BenchRenderOptions& o, const fs::path& dir,
                               const Eigen::Vector2i& size) {
    auto ml = curvature::sampleFieldOnBox(curvature::MarschnerLobb(), 41, Eigen::Vector3d(-1, -1, -1),
                                          Eigen::Vector3d(1, 1, 1));
    const fs::path mlPath = dir / "ml41.nrrd";
    curvature::writeNrrd(mlPath, *ml);
    writeMiteTables(dir);
    const Eigen::Vector3d eye(4.0, 3.0, 2.5);
    const double fov = 30.0;
    render::RenderSettings s;
    s.camera = render::Camera::perspective(eye, Eigen::Vector3d::Zero(), {0, 0, 1}, fov, size);
    s.mode = render::Mode::Volume;
    s.filters = curvature::FilterSet::fromSpec("bspline3");
    s.inside = curvature::Inside::Higher;  // Teem's sign (-side 1)
    s.shading = render::Shading::Phong;
    s.transfer = curvflowTables();
    s.stepVoxels = o.stepWorld / 0.05;
    s.refStepVoxels = s.stepVoxels;  // -ref = -step: no correction on either side
    s.refineVoxels = std::min(1e-3, s.stepVoxels);
    s.opacityCutoff = 0.99;

    std::printf("volume mode: Marschner-Lobb 41^3, %dx%d, step %g world, bspline3 set, "
                "mean-curvature colour x value opacity\n",
                size.x(), size.y(), o.stepWorld);
    nlohmann::json vol;
    for (int threads : {1, 2}) {
        s.threads = threads;
        render::RenderStats st;
        render::Image img;
        const double sec = timedRender(*ml, s, o.timing.repeats, img, st);
        const double perThread = st.samples / sec / threads;
        std::printf("  curvflow  %d thread(s): %.3f s, %llu samples, %.2f M samples/s/thread\n",
                    threads, sec, (unsigned long long)st.samples, perThread * 1e-6);
        vol["curvflow_threads_" + std::to_string(threads)] = {
            {"seconds", sec}, {"samples", st.samples}, {"samples_per_second_per_thread", perThread},
            {"shade_probes", st.shadeProbes}, {"early_terminations", st.earlyTerminations},
            {"transparent_cell_skips", st.transparentCells}, {"outside_band", st.outsideBand}};
        if (threads == 1) {
            render::writeExr(dir / "ml-curvflow.exr", img, render::renderMetadata(*ml, s, &st));
            render::writePng(dir / "ml-curvflow.png", img);
        }
    }
    const double oursSec = vol["curvflow_threads_1"]["seconds"].get<double>();
    const double oursRate = vol["curvflow_threads_1"]["samples_per_second_per_thread"].get<double>();
    if (!o.timing.noTeem && runQuiet("command -v teem-miter")) {
        std::ostringstream cmd;
        cmd << "teem-miter -i " << shellQuote(mlPath.string()) << " -txf "
            << shellQuote((dir / "txf-opacity.nrrd").string()) << " "
            << shellQuote((dir / "txf-mcurv.nrrd").string()) << " -fr " << eye.x() << " "
            << eye.y() << " " << eye.z() << " -at 0 0 0 -up 0 0 1 -dn -2 -di 0 -df 2 -ar -fv "
            << fov << " -is " << size.x() << " " << size.y()
            << " -k00 cubic:1,0 -k11 cubicd:1,0 -k22 cubicdd:1,0 -side 1 -step " << o.stepWorld
            << " -ref " << o.stepWorld << " -n1 0.99 -nt 1 -o "
            << shellQuote((dir / "ml-teem.nrrd").string()) << " > "
            << shellQuote((dir / "teem-miter.log").string()) << " 2>&1";
        std::vector<double> secs;
        bool ok = true;
        for (int r = 0; r < o.timing.repeats && ok; ++r) {
            WallTimer t;
            ok = std::system(cmd.str().c_str()) == 0;
            secs.push_back(t.seconds());
        }
        if (ok) {
            const double sec = median(secs);
            const std::string log = readFile(dir / "teem-miter.log");
            // "rendering time = T secs", "sampling rate = R Khz" (its own count of samples).
            double teemRender = 0.0, teemKhz = 0.0;
            if (auto p = log.rfind("rendering time = "); p != std::string::npos)
                teemRender = std::atof(log.c_str() + p + 17);
            if (auto p = log.rfind("sampling rate = "); p != std::string::npos)
                teemKhz = std::atof(log.c_str() + p + 16);
            std::printf("  teem-miter 1 thread:  render %.3f s, %.2f M samples/s (its count)\n",
                        teemRender, teemKhz * 1e-3);
            std::printf("  ratio curvflow/teem samples/s per thread: %.2fx; render time "
                        "teem/curvflow (1 thread): %.2fx\n",
                        oursRate / (teemKhz * 1e3), teemRender / oursSec);
            vol["teem_render_seconds"] = teemRender;
            vol["teem_samples_per_second"] = teemKhz * 1e3;
            std::printf("  teem-miter 1 thread:  %.3f s wall (process and volume load included)\n",
                        sec);
            vol["teem_miter"] = {{"wall_seconds", sec}, {"command", cmd.str()}};
            vol["render_time_ratio_teem_over_curvflow_1_thread"] = teemRender / oursSec;
        } else {
            std::printf("  teem-miter failed: see %s\n", (dir / "teem-miter.log").string().c_str());
            vol["teem_miter"] = {{"failed", true}, {"command", cmd.str()}};
        }
    } else {
        std::printf("  teem-miter not run (missing or --no-teem)\n");
    }
    vol["curvflow_samples_per_second_1_thread"] = oursRate;
    return vol;
}

/// Surface mode: the head CT's bone surface as a level set (a large sphere when the CT is
/// not fetched), curvflow on 1 and 2 threads.
nlohmann::json benchSurfaceMode(const BenchRenderOptions& o, const fs::path& dir,
                                const Eigen::Vector2i& size) {
    nlohmann::json surf;
    const fs::path ct = fs::path(o.surfaceInput).is_absolute() ? fs::path(o.surfaceInput)
                                                               : sourceDir() / o.surfaceInput;
    openvdb::FloatGrid::Ptr ls;
    std::string what;
    if (fs::exists(ct)) {
        ls = levelset::volumeToLevelSet(*curvature::readNrrd(ct), o.surfaceIso, true);
        what = "head CT bone surface (" + ct.string() + " at " + std::to_string(o.surfaceIso) + ")";
    } else {
        ls = levelset::makeScene("sphere,voxels=260");
        what = "scene sphere,voxels=260 (head CT not fetched: scripts/fetch-data)";
    }
    const std::uint64_t active = ls->activeVoxelCount();
    std::printf("surface mode: %s, %llu active voxels, %dx%d\n", what.c_str(),
                (unsigned long long)active, size.x(), size.y());
    render::RenderSettings ss;
    ss.camera = autoCamera(*ls, Eigen::Vector3d(0.3, -1.0, 0.35), {0, 0, 1}, size);
    ss.transfer = render::TransferFunction::preset("total", 0.5 / ls->voxelSize()[0]);
    ss.aovs = {"depth", "total"};
    for (int threads : {1, 2}) {
        ss.threads = threads;
        render::RenderStats st;
        render::Image img;
        const double sec = timedRender(*ls, ss, o.timing.repeats, img, st);
        std::printf("  curvflow %d thread(s): %.3f s, %llu samples (%llu in inactive cells), %llu hits, "
                    "skipped %.0f%%\n",
                    threads, sec, (unsigned long long)st.samples,
                    (unsigned long long)st.inactiveCells, (unsigned long long)st.hits,
                    100 * st.lengthSkippedWorld / (st.lengthSkippedWorld + st.lengthMarchedWorld));
        surf["curvflow_threads_" + std::to_string(threads)] = {
            {"seconds", sec}, {"samples", st.samples}, {"hits", st.hits},
            {"inactive_cell_samples", st.inactiveCells},
            {"length_skipped_world", st.lengthSkippedWorld},
            {"length_marched_world", st.lengthMarchedWorld}};
        if (threads == 2) {
            render::writeExr(dir / "surface.exr", img, render::renderMetadata(*ls, ss, &st));
            render::writePng(dir / "surface.png", img);
        }
    }
    surf["input"] = what;
    surf["active_voxels"] = active;
    surf["goal_seconds_2_threads"] = 0.5;
    return surf;
}

int runBench(const BenchRenderOptions& o, const CLI::App& app, const GlobalOptions& global) {
    Manifest manifest("bench render", global);
    manifest.recordOptions(app);
    const fs::path dir = o.output.path();
    makeOutputDir(dir);
    const Eigen::Vector2i size = o.frame.imageSize();
    const auto want = [&](const char* part) {
        return std::find(o.parts.begin(), o.parts.end(), part) != o.parts.end();
    };
    if (want("volume")) manifest.results()["volume"] = benchVolumeMode(o, dir, size);
    if (want("surface")) manifest.results()["surface"] = benchSurfaceMode(o, dir, size);
    manifest.setStatus("ok");
    manifest.write(dir);
    return kExitOk;
}

}  // namespace

Command addBenchRenderCommand(CLI::App& parent, const GlobalOptions& global) {
    CLI::App* app = parent.add_subcommand(
        "render", "raycaster vs teem-miter (Marschner-Lobb 41^3, volume mode) and surface mode "
                  "on the head CT bone level set; the median of --repeats");
    app->option_defaults()->always_capture_default();
    auto o = std::make_shared<BenchRenderOptions>();
    o->output.add(*app, OutputOptions::Spec().out("out/bench-render"));
    o->frame.add(*app, FrameOptions::Spec().size("512x512"));
    app->add_option("--step", o->stepWorld, "volume-mode step, world units (ML spacing 0.05)");
    o->timing.add(*app, TimingOptions::Spec().repeats(3).noTeem());
    app->add_option("--surface-input", o->surfaceInput, "scalar volume for the surface benchmark");
    app->add_option("--surface-iso", o->surfaceIso, "its isovalue (CT bone: 300 HU)");
    app->add_option("--parts", o->parts, "which benchmarks to run: volume, surface (comma list)")
        ->delimiter(',')
        ->check(CLI::IsMember({"volume", "surface"}));
    return {app, [o, app, &global]() -> int { return runBench(*o, *app, global); }};
}

}  // namespace curvflow::experiments
