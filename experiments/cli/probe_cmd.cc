// SPDX-License-Identifier: Apache-2.0
/// @file experiments/cli/probe_cmd.cc
/// @brief `curvflow probe`: measure value, derivatives and curvature of a field at a list of
/// world points (paper Sec. 3-4). Interface kept stable: scripts call it.
///
///   curvflow probe --input FILE [--grid NAME] --points FILE.csv|FILE.nrrd --filters SET
///                  --measures k1,k2,... --inside lower|higher [--view x,y,z] --out FILE.csv|.nrrd
///
/// Points: world `x,y,z` rows (commas or blanks; one header line and `#` comments allowed), or
/// a 3 x N (or 4 x N, as `teem-gprobe -pi` takes) NRRD. Output: a table with columns
/// `x,y,z`, one per scalar measure (vectors `name_x,name_y,name_z`, symmetric matrices
/// `name_xx,name_xy,name_xz,name_yy,name_yz,name_zz`), then `flags` (1 outside band,
/// 2 small gradient); CSV with a header, or a binary NRRD of doubles with columns fastest
/// (sizes C N, the column names in the `columns:=` key). manifest.json goes beside it.
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "curvature/measure.h"
#include "curvature/probe_batch.h"
#include "curvature/util/atomic_file.h"
#include "curvature/util/error.h"
#include "curvature/volume_io.h"
#include "experiments/cli/commands.h"
#include "experiments/common/inputs.h"

namespace curvflow::experiments {

namespace fs = std::filesystem;
using namespace curvflow::curvature;

namespace {

bool endsWith(std::string s, const std::string& suffix) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

/// World points from a CSV/whitespace text file or a 3xN / 4xN NRRD. @throw IoError
std::vector<Eigen::Vector3d> readPoints(const fs::path& path) {
    std::vector<Eigen::Vector3d> pts;
    if (endsWith(path.string(), ".nrrd") || endsWith(path.string(), ".nhdr")) {
        const NrrdArray a = readNrrdArray(path);
        const auto& sz = a.header.sizes;
        CF_CHECK(IoError, (sz.size() == 2 && (sz[0] == 3 || sz[0] == 4)) ||
                              (sz.size() == 1 && sz[0] == 3),
                 "points '", path.string(), "': need a 3 x N (or 4 x N) NRRD, got sizes of ",
                 sz.size(), " axes starting ", sz.empty() ? 0 : sz[0]);
        const std::size_t stride = sz[0], n = sz.size() == 2 ? sz[1] : 1;
        pts.reserve(n);
        for (std::size_t i = 0; i < n; ++i) {
            pts.emplace_back(a.data[i * stride], a.data[i * stride + 1], a.data[i * stride + 2]);
        }
        return pts;
    }
    std::ifstream in(path);
    CF_CHECK(IoError, static_cast<bool>(in), "points '", path.string(), "': cannot open");
    std::string line;
    std::size_t lineNo = 0;
    bool sawHeader = false;
    while (std::getline(in, line)) {
        ++lineNo;
        std::size_t first = line.find_first_not_of(" \t\r");
        if (first == std::string::npos || line[first] == '#') continue;
        for (char& c : line) {
            if (c == ',' || c == ';' || c == '\t' || c == '\r') c = ' ';
        }
        std::istringstream is(line);
        double v[3];
        if (!(is >> v[0] >> v[1] >> v[2])) {
            CF_CHECK(IoError, pts.empty() && !sawHeader, "points '", path.string(), "' line ",
                     lineNo, ": expected 'x,y,z', got '", line, "'");
            sawHeader = true;  // one header line allowed, before the data
            continue;
        }
        CF_CHECK(IoError, std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]),
                 "points '", path.string(), "' line ", lineNo, ": non-finite coordinate");
        pts.emplace_back(v[0], v[1], v[2]);
    }
    CF_CHECK(IoError, !pts.empty(), "points '", path.string(), "': no points");
    return pts;
}

Eigen::Vector3d parseVec3(const std::string& s, const std::string& what) {
    std::string t = s;
    for (char& c : t) {
        if (c == ',') c = ' ';
    }
    std::istringstream is(t);
    Eigen::Vector3d v;
    std::string rest;
    CF_CHECK(ConfigError, (is >> v[0] >> v[1] >> v[2]) && !(is >> rest) && v.allFinite(), what,
             ": expected 'x,y,z', got '", s, "'");
    return v;
}

}  // namespace

Command addProbeCommand(CLI::App& parent, const GlobalOptions& global) {
    CLI::App* app = parent.add_subcommand(
        "probe", "Measure value, derivatives and curvature at world points (CSV or NRRD table)");
    struct Options {
        std::string input, grid, points, filters = "bspline3", measures = "k1,k2", inside,
                                         view = "0,0,1", out;
        double gradientThreshold = 1e-9;
    };
    auto opt = std::make_shared<Options>();
    app->add_option("--input,-i", opt->input,
                    "field: .vdb (float grid), .nrrd/.nhdr volume, mesh, or scene:NAME[,k=v...]")
        ->required();
    app->add_option("--grid", opt->grid, "grid name in a .vdb (default: the first float grid)");
    app->add_option("--points,-p", opt->points,
                    "world points: CSV 'x,y,z' rows (one header line allowed) or a 3xN NRRD")
        ->required();
    std::string setList;
    for (const std::string& s : namedFilterSets()) setList += (setList.empty() ? "" : ", ") + s;
    app->add_option("--filters,-k", opt->filters,
                    "filter set: " + setList + ", or 'value/d1/d2' kernel specs");
    std::string measureList;
    for (const std::string& s : measureNames()) measureList += (measureList.empty() ? "" : ",") + s;
    app->add_option("--measures,-m", opt->measures, "comma-separated measures: " + measureList);
    app->add_option("--inside", opt->inside,
                    "'lower' (SDFs: negative inside) or 'higher' (CT: dense inside; Teem's sign)")
        ->required()
        ->check(CLI::IsMember({"lower", "higher"}));
    app->add_option("--view", opt->view, "view direction x,y,z for kv and ndotv");
    app->add_option("--gradient-threshold", opt->gradientThreshold,
                    "|g| (world) at or below which curvature is undefined (flag 2)");
    app->add_option("--out,-o", opt->out, "output table: .csv, or .nrrd (binary, columns fastest)")
        ->required();

    return {app, [app, opt, &global]() -> int {
        const FilterSet filters = FilterSet::fromSpec(opt->filters);
        const MeasureSet set = MeasureSet::parse(opt->measures);
        const Inside inside = parseInside(opt->inside);
        const Eigen::Vector3d view = parseVec3(opt->view, "--view");
        const fs::path out(opt->out);
        const bool nrrdOut = endsWith(out.string(), ".nrrd");
        CF_CHECK(ConfigError, nrrdOut || endsWith(out.string(), ".csv"), "--out '", opt->out,
                 "': must end in .csv or .nrrd");
        const fs::path dir = out.parent_path().empty() ? fs::path(".") : out.parent_path();
        makeOutputDir(dir);

        Manifest manifest("probe", global);
        manifest.recordOptions(*app);
        manifest.setParameter("filters_spec", filters.spec());
        const LoadedInput loaded =
            manifest.phase("load", [&] { return loadInput(opt->input, opt->grid); });
        const openvdb::FloatGrid::Ptr grid = loaded.grid;
        if (!loaded.file.empty()) manifest.addInput(loaded.file, "field");
        manifest.setParameter("input_description", loaded.description);
        std::vector<Eigen::Vector3d> points =
            manifest.phase("read_points", [&] { return readPoints(opt->points); });
        manifest.addInput(opt->points, "points");

        EvaluateOptions evalOpt;
        evalOpt.gradientThreshold = opt->gradientThreshold;
        const std::size_t M = static_cast<std::size_t>(tableColumns(set));  // measures + flags
        std::vector<double> table(M * points.size());
        WallTimer probeTimer;
        manifest.phase("probe", [&] {
            measureTable(*grid, filters, set, inside, points.data(), points.size(), table.data(),
                         view, evalOpt);
        });
        const double probeSeconds = probeTimer.seconds();

        // columns: x,y,z, the asked measures' components, flags
        std::vector<std::string> columns = {"x", "y", "z"};
        for (const std::string& c : tableColumnNames(set)) columns.push_back(c);
        std::size_t outside = 0, small = 0;
        for (std::size_t i = 0; i < points.size(); ++i) {
            const auto flags = static_cast<std::uint32_t>(table[i * M + M - 1]);
            outside += (flags & kOutsideBand) != 0;
            small += (flags & kSmallGradient) != 0;
        }
        manifest.phase("write", [&] {
            const std::size_t C = columns.size();
            if (nrrdOut) {
                std::vector<double> rows;
                rows.reserve(C * points.size());
                for (std::size_t i = 0; i < points.size(); ++i) {
                    for (int a = 0; a < 3; ++a) rows.push_back(points[i][a]);
                    rows.insert(rows.end(), table.begin() + i * M, table.begin() + (i + 1) * M);
                }
                NrrdWriteOptions wo;
                wo.type = "double";
                std::string names;
                for (const std::string& c : columns) names += (names.empty() ? "" : ",") + c;
                wo.keyValues["columns"] = names;
                wo.comments.push_back("curvflow probe table: one row per point, columns fastest");
                writeNrrdArray(out, rows, {C, points.size()}, wo);
            } else {
                std::string csv;
                csv.reserve(points.size() * C * 20);
                for (std::size_t c = 0; c < C; ++c) csv += (c ? "," : "") + columns[c];
                csv += "\n";
                char buf[32];
                for (std::size_t i = 0; i < points.size(); ++i) {
                    for (std::size_t c = 0; c < C; ++c) {
                        const double v = c < 3 ? points[i][static_cast<int>(c)] : table[i * M + c - 3];
                        if (c + 1 == C) {
                            std::snprintf(buf, sizeof buf, "%u\n", static_cast<unsigned>(v));
                        } else {
                            std::snprintf(buf, sizeof buf, "%.17g,", v);
                        }
                        csv += buf;
                    }
                }
                writeFileAtomically(out, csv);
            }
        });
        manifest.addOutput(out);
        auto& res = manifest.results();
        res["points"] = points.size();
        res["columns"] = columns;
        res["flagged_outside_band"] = outside;
        res["flagged_small_gradient"] = small;
        res["probe_ns_per_point"] = points.empty() ? 0.0 : 1e9 * probeSeconds / points.size();
        res["grid"] = {{"name", grid->getName()},
                       {"active_voxels", grid->activeVoxelCount()},
                       {"voxel_size", {grid->voxelSize()[0], grid->voxelSize()[1],
                                       grid->voxelSize()[2]}}};
        manifest.setStatus("ok");
        manifest.write(dir);
        if (!global.quiet) {
            std::fprintf(stderr, "curvflow probe: %zu points (%zu outside band, %zu small gradient) "
                                 "-> %s\n", points.size(), outside, small, out.string().c_str());
        }
        return kExitOk;
    }};
}

}  // namespace curvflow::experiments
