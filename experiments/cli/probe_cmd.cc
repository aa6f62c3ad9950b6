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
#include "experiments/common/option_groups.h"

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

struct ProbeOptions {
    InputOptions input;
    FrameOptions frame;  // --filters
    MeasureOptions measures;
    OutputOptions output;
    std::string points;
    std::string view = "0,0,1";
    double gradientThreshold = 1e-9;
};

/// The table as CSV (a header, %.17g values, the flags as an integer) or as a binary NRRD of
/// doubles, columns fastest.
void writeTable(const fs::path& out, const std::vector<std::string>& columns,
                const std::vector<Eigen::Vector3d>& points, const std::vector<double>& table,
                std::size_t M) {
    const std::size_t C = columns.size();
    if (endsWith(out.string(), ".nrrd")) {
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
        return;
    }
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

int runProbe(const ProbeOptions& o, const CLI::App& app, const GlobalOptions& global) {
    // ---- configure: everything that can be refused before the field is loaded ----
    const FilterSet filters = o.frame.filterSet();
    const MeasureSet set = MeasureSet::parse(o.measures.measures);
    const Inside inside = parseInside(o.input.inside);
    const Eigen::Vector3d view = parseVec3(o.view, "--view");
    const fs::path out = o.output.path();
    CF_CHECK(ConfigError, endsWith(out.string(), ".nrrd") || endsWith(out.string(), ".csv"),
             "--out '", o.output.out, "': must end in .csv or .nrrd");
    const fs::path dir = out.parent_path().empty() ? fs::path(".") : out.parent_path();
    makeOutputDir(dir);

    Manifest manifest("probe", global);
    manifest.recordOptions(app);
    manifest.setParameter("filters_spec", filters.spec());
    const LoadedInput loaded = o.input.load(manifest, "field");
    const openvdb::FloatGrid::Ptr grid = loaded.grid;
    std::vector<Eigen::Vector3d> points =
        manifest.phase("read_points", [&] { return readPoints(o.points); });
    manifest.addInput(o.points, "points");

    // ---- probe ----
    EvaluateOptions evalOpt;
    evalOpt.gradientThreshold = o.gradientThreshold;
    const std::size_t M = static_cast<std::size_t>(tableColumns(set));  // measures + flags
    std::vector<double> table(M * points.size());
    WallTimer probeTimer;
    manifest.phase("probe", [&] {
        measureTable(*grid, filters, set, inside, points.data(), points.size(), table.data(),
                     view, evalOpt);
    });
    const double probeSeconds = probeTimer.seconds();

    // ---- write: columns x,y,z, the asked measures' components, flags ----
    std::vector<std::string> columns = {"x", "y", "z"};
    for (const std::string& c : tableColumnNames(set)) columns.push_back(c);
    std::size_t outside = 0, small = 0;
    for (std::size_t i = 0; i < points.size(); ++i) {
        const auto flags = static_cast<std::uint32_t>(table[i * M + M - 1]);
        outside += (flags & kOutsideBand) != 0;
        small += (flags & kSmallGradient) != 0;
    }
    manifest.phase("write", [&] { writeTable(out, columns, points, table, M); });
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
}

}  // namespace

Command addProbeCommand(CLI::App& parent, const GlobalOptions& global) {
    CLI::App* app = parent.add_subcommand(
        "probe", "Measure value, derivatives and curvature at world points (CSV or NRRD table "
                 "--out: .csv, or .nrrd, binary, columns fastest)");
    auto o = std::make_shared<ProbeOptions>();
    o->input.add(*app, InputOptions::Spec().inputRequired().insideRequired().shortNames());
    app->add_option("--points,-p", o->points,
                    "world points: CSV 'x,y,z' rows (one header line allowed) or a 3xN NRRD")
        ->required();
    o->frame.add(*app, FrameOptions::Spec().filters().shortNames());
    o->measures.add(*app, MeasureOptions::Spec().measures("k1,k2").shortNames());
    app->add_option("--view", o->view, "view direction x,y,z for kv and ndotv");
    app->add_option("--gradient-threshold", o->gradientThreshold,
                    "|g| (world) at or below which curvature is undefined (flag 2)");
    o->output.add(*app, OutputOptions::Spec().outRequired().shortNames());
    return {app, [app, o, &global]() -> int { return runProbe(*o, *app, global); }};
}

}  // namespace curvflow::experiments
