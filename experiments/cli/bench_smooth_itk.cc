// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/bench_smooth_itk.cc
/// @brief The ITK side of `curvflow bench smooth`'s race. ITK is raced through
/// `curvflow-itk-smooth` (bench/itk/, built only when ITK 5.2 is found): each scene is written
/// as a dense NRRD of the signed distance in voxels (unit spacing, the index box of the
/// grid's active voxels plus kItkPadVoxels), the ITK filter runs on it in a child process
/// that times Update() alone, and its state after chosen iterations is read back onto the
/// scene's transform and measured with the same shapeError() our rows use.
#include <cmath>
#include <cstdlib>
#include <iomanip>
#include <set>
#include <sstream>

#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "experiments/cli/bench_smooth.h"
#include "experiments/common/options.h"
#include "experiments/common/voxel_nrrd.h"
#include "levelset/narrow_band.h"
#include "levelset/scenes.h"

namespace curvflow::experiments::bench_smooth {

namespace fs = std::filesystem;

double ItkRun::cumulativeMs(int k) const {
    return k > 0 ? info["cumulative_ms"][k - 1].get<double>() : 0.0;
}

double ItkRun::timeWorld(int k) const {
    double t = 0;
    for (int i = 0; i < k; ++i) t += info["dt"][i].get<double>();
    return t * dx * dx;
}

double ItkRun::activeSum(int k) const {
    double s = 0;
    for (int i = 0; i < k; ++i) s += info["active"][i].get<double>();
    return s;
}

ItkRun runItk(const fs::path& exe, const std::string& sceneSpec, const std::string& filter, int n,
              int m, double conductance, int threads, const fs::path& dir) {
    ItkRun run;
    auto grid = levelset::makeScene(sceneSpec);
    run.dx = grid->voxelSize()[0];
    const levelset::SceneSpec spec = levelset::parseSceneSpec(sceneSpec);
    levelset::SceneSpec truth = spec;
    truth.noiseVoxels = 0.0;
    const openvdb::CoordBBox box = itkBox(*grid);
    std::ostringstream tagStream;
    tagStream << spec.name << spec.voxels << (spec.noiseVoxels > 0 ? "-noisy" : "");
    const std::string tag = tagStream.str();
    const fs::path input = dir / (tag + ".nrrd");
    writeVoxelNrrd(input, *grid, box);  // always: the name does not hold noise and seed
    run.errAt[0] = levelset::shapeError(*grid, truth).rmsVoxels;

    std::set<int> snaps;
    for (int k = 1; k <= n; ++k) snaps.insert(k);
    for (double f : {1.5, 2.0, 3.0, 4.0, 5.0, 7.5, 10.0}) {
        const int k = int(std::lround(f * n));
        if (k <= m) snaps.insert(k);
    }
    snaps.insert(m);
    std::ostringstream list;
    for (int k : snaps) list << (list.tellp() > 0 ? "," : "") << k;
    const fs::path prefix = dir / (tag + "-" + filter + "-");
    const fs::path output = dir / (tag + "-" + filter + "-out.nrrd");
    const fs::path json = dir / (tag + "-" + filter + ".json");
    run.json = json;
    const fs::path log = dir / (tag + "-" + filter + ".log");
    std::ostringstream cmd;
    cmd << shellQuote(exe.string()) << " --input " << shellQuote(input.string()) << " --output "
        << shellQuote(output.string()) << " --filter " << filter << " --iterations " << m
        << " --threads " << threads;
    if (filter == "aniso") cmd << " --conductance " << std::setprecision(9) << conductance;
    cmd << " --snapshots " << list.str() << " --snapshot-prefix " << shellQuote(prefix.string());
    run.command = cmd.str();
    // The child's stdout goes to a temporary name, renamed once it exited 0 (no half file).
    const fs::path jsonTmp = dir / (".tmp-" + tag + "-" + filter + ".json");
    const int rc = std::system((run.command + " > " + shellQuote(jsonTmp.string()) + " 2> " +
                                shellQuote(log.string()))
                                   .c_str());
    {
        std::error_code ec;
        if (rc == 0) fs::rename(jsonTmp, json, ec);
        fs::remove(jsonTmp, ec);
    }
    auto cleanup = [&] {
        std::error_code ec;
        if (fs::exists(log) && fs::file_size(log, ec) == 0) fs::remove(log, ec);
        for (int k : snaps) {
            std::ostringstream name;
            name << prefix.string() << std::setw(4) << std::setfill('0') << k << ".nrrd";
            fs::remove(name.str(), ec);
        }
        fs::remove(output, ec);
    };
    if (rc != 0) {
        std::string why = fs::exists(log) ? readFile(log) : std::string();
        if (auto p = why.find('\n'); p != std::string::npos) why.resize(p);
        run.reason = "curvflow-itk-smooth failed (exit status " + std::to_string(rc) + ")" +
                     (why.empty() ? "" : ": " + why);
        cleanup();
        return run;
    }
    try {
        run.info = nlohmann::json::parse(readFile(json));
        for (int k : snaps) {
            std::ostringstream name;
            name << prefix.string() << std::setw(4) << std::setfill('0') << k << ".nrrd";
            run.errAt[k] = levelset::shapeError(*readVoxelNrrd(name.str(), *grid, box), truth).rmsVoxels;
        }
        run.ok = true;
    } catch (const std::exception& e) {
        run.reason = std::string("reading curvflow-itk-smooth's results: ") + e.what();
    }
    cleanup();
    return run;
}

Row itkRow(const ItkRun& r, const std::string& sceneSpec, const std::string& filter, int k,
           const Row& ours) {
    Row row;
    row.scene = sceneSpec;
    row.method = "itk-" + filter;
    row.iterations = k;
    row.time = r.timeWorld(k);
    const double ms = r.cumulativeMs(k);
    row.msPerIteration = ms / k;
    row.updatesPerSecond = ms > 0 ? r.activeSum(k) / (ms / 1e3) : 0.0;
    row.rmsErrorVoxels = r.errAt.at(k);
    row.renormFraction = kNaN;
    row.bandVoxels = r.info["layer_voxels"].get<std::size_t>();
    row.status = "ok";
    row.pairedWith = ours.method;
    row.itkOverOursMs = row.msPerIteration / ours.msPerIteration;
    return row;
}

EqualError equalError(const std::string& scene, const std::string& filter, const Row& ours,
                      const Curve& curve, const ItkRun& r) {
    EqualError e;
    e.scene = scene;
    e.itkMethod = "itk-" + filter;
    e.ourMethod = ours.method;
    e.iterations = ours.iterations;
    e.ourErr = ours.rmsErrorVoxels;
    e.ourMs = curve.ms.back();
    e.itkErr = r.errAt.at(e.iterations);
    e.itkMs = r.cumulativeMs(e.iterations);
    e.itkRunIterations = r.errAt.rbegin()->first;
    for (const auto& [k, err] : r.errAt) {
        if (k > 0 && err <= e.ourErr) {
            e.itkItersToOurErr = k;
            e.itkMsToOurErr = r.cumulativeMs(k);
            break;
        }
    }
    for (std::size_t j = 1; j < curve.err.size(); ++j) {
        if (curve.err[j] <= e.itkErr) {
            e.ourItersToItkErr = int(j);
            e.ourMsToItkErr = curve.ms[j];
            break;
        }
    }
    return e;
}

std::string num(double v) {
    if (!std::isfinite(v)) return "";
    std::ostringstream o;
    o << std::setprecision(6) << v;
    return o.str();
}

std::string equalErrorCsv(const std::vector<EqualError>& rows) {
    std::ostringstream o;
    o << "scene,itk_method,our_method,iterations,our_rms_error_voxels,itk_rms_error_voxels,"
         "our_ms,itk_ms,itk_over_ours_ms,itk_iterations_to_our_error,itk_ms_to_our_error,"
         "itk_over_ours_ms_at_our_error,our_iterations_to_itk_error,our_ms_to_itk_error,"
         "itk_run_iterations\n";
    for (const EqualError& e : rows) {
        o << '"' << e.scene << "\"," << e.itkMethod << ',' << e.ourMethod << ',' << e.iterations
          << ',' << num(e.ourErr) << ',' << num(e.itkErr) << ',' << num(e.ourMs) << ','
          << num(e.itkMs) << ',' << num(e.itkMs / e.ourMs) << ','
          << (e.itkItersToOurErr > 0 ? std::to_string(e.itkItersToOurErr) : "") << ','
          << num(e.itkMsToOurErr) << ',' << num(e.itkMsToOurErr / e.ourMs) << ','
          << (e.ourItersToItkErr > 0 ? std::to_string(e.ourItersToItkErr) : "") << ','
          << num(e.ourMsToItkErr) << ',' << e.itkRunIterations << '\n';
    }
    return o.str();
}

nlohmann::json equalErrorJson(const std::vector<EqualError>& rows) {
    nlohmann::json eq = nlohmann::json::array();
    for (const EqualError& e : rows) {
        eq.push_back({{"scene", e.scene}, {"itk_method", e.itkMethod},
                      {"our_method", e.ourMethod}, {"iterations", e.iterations},
                      {"our_rms_error_voxels", e.ourErr}, {"itk_rms_error_voxels", e.itkErr},
                      {"our_ms", e.ourMs}, {"itk_ms", e.itkMs},
                      {"itk_over_ours_ms", e.itkMs / e.ourMs},
                      {"itk_iterations_to_our_error", e.itkItersToOurErr},
                      {"itk_over_ours_ms_at_our_error",
                       e.itkItersToOurErr > 0 ? nlohmann::json(e.itkMsToOurErr / e.ourMs)
                                              : nlohmann::json()},
                      {"our_iterations_to_itk_error", e.ourItersToItkErr}});
    }
    return eq;
}

fs::path findItk(const std::string& given) {
    if (!given.empty()) {
        CF_CHECK(ConfigError, fs::exists(given), "--itk: '", given, "' does not exist");
        return given;
    }
    std::error_code ec;
    const fs::path self = fs::read_symlink("/proc/self/exe", ec);
    if (ec) return {};
    const fs::path p = self.parent_path() / "curvflow-itk-smooth";
    return fs::exists(p) ? p : fs::path();
}

}  // namespace curvflow::experiments::bench_smooth
