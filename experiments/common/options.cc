// SPDX-License-Identifier: Apache-2.0
#include "experiments/common/options.h"

#include <cmath>
#include <cstdlib>
#include <sstream>

#include "curvature/util/error.h"

namespace curvflow::experiments {

Eigen::Vector2i parseSize(const std::string& s, const char* option) {
    int w = 0, h = 0;
    char x = 0, extra = 0;
    std::istringstream in(s);
    in >> w >> x >> h;
    CF_CHECK(ConfigError, in && !(in >> extra) && (x == 'x' || x == 'X') && w > 0 && h > 0 &&
                              w <= 16384 && h <= 16384,
             option, " '", s, "': expected WxH with 1 <= W, H <= 16384");
    return {w, h};
}

Eigen::Vector3d parseVec3(const std::string& s, const char* option) {
    Eigen::Vector3d v;
    char c1 = 0, c2 = 0, extra = 0;
    std::istringstream in(s);
    in >> v[0] >> c1 >> v[1] >> c2 >> v[2];
    CF_CHECK(ConfigError, in && !(in >> extra) && c1 == ',' && c2 == ',' && v.allFinite(), option,
             " '", s, "': expected x,y,z");
    return v;
}

render::Camera autoCamera(const openvdb::FloatGrid& grid, const Eigen::Vector3d& dir,
                          const Eigen::Vector3d& up, const Eigen::Vector2i& size) {
    CF_CHECK(ConfigError, dir.norm() > 0, "camera: zero view direction");
    const openvdb::CoordBBox b = grid.evalActiveVoxelBoundingBox();
    CF_CHECK(ConfigError, !b.empty(), "grid '", grid.getName(), "' has no active voxels to frame");
    const openvdb::BBoxd w = grid.transform().indexToWorld(b);
    const Eigen::Vector3d lo(w.min().x(), w.min().y(), w.min().z()),
        hi(w.max().x(), w.max().y(), w.max().z());
    const Eigen::Vector3d centre = 0.5 * (lo + hi);
    const double radius = 0.5 * (hi - lo).norm();
    const double fov = 30.0;
    const double aspect = std::min(1.0, double(size.x()) / size.y());
    // the bounding sphere just fits the narrower image side (a box fills it more tightly)
    const double dist = 0.85 * radius / std::sin(0.5 * fov * M_PI / 180.0) / aspect;
    const Eigen::Vector3d d = dir.normalized();
    Eigen::Vector3d u = up;
    if (std::abs(d.dot(u.normalized())) > 0.98) u = Eigen::Vector3d(0, 1, 0);
    return render::Camera::perspective(centre + dist * d, centre, u, fov, size);
}

std::string shellQuote(const std::string& s) {
    std::string q = "'";
    for (char c : s) q += (c == '\'') ? std::string("'\\''") : std::string(1, c);
    return q + "'";
}

bool runQuiet(const std::string& command) {
    return std::system((command + " >/dev/null 2>&1").c_str()) == 0;
}

std::filesystem::path sourceDir() { return CURVFLOW_SOURCE_DIR; }

bool runPlot(const std::string& kind, const std::filesystem::path& csv,
             const std::filesystem::path& outDir) {
    const std::filesystem::path plot = sourceDir() / "scripts" / "plot";
    if (!std::filesystem::exists(plot)) return false;
    // Debian's python3 (where python3-matplotlib lives), even when another python3 is first on PATH
    const std::string python =
        std::filesystem::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
    return runQuiet(python + " " + shellQuote(plot.string()) + " " + kind + " " +
                    shellQuote(csv.string()) + " " + shellQuote(outDir.string()));
}

}  // namespace curvflow::experiments
