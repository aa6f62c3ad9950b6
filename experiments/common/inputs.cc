// SPDX-License-Identifier: Apache-2.0
#include "experiments/common/inputs.h"

#include <openvdb/io/File.h>
#include <openvdb/tools/GridTransformer.h>
#include <openvdb/tools/LevelSetRebuild.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <sstream>

#include "curvature/fields.h"
#include "curvature/util/error.h"
#include "curvature/volume_formats.h"
#include "curvature/volume_io.h"
#include "levelset/scenes.h"

namespace curvflow::experiments {

namespace fs = std::filesystem;

namespace {

std::string lowerExtension(const fs::path& p) {
    std::string e = p.extension().string();
    std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
    return e;
}

LoadedInput loadVdb(const fs::path& path, const std::string& gridName) {
    CF_CHECK(IoError, fs::exists(path), path.string(), ": no such file");
    openvdb::io::File file(path.string());
    try {
        file.open(/*delayLoad=*/false);
    } catch (const std::exception& e) {
        throw IoError(detail::concat(path.string(), ": not a readable OpenVDB file (", e.what(), ")"));
    }
    openvdb::GridPtrVecPtr grids;
    try {
        grids = file.getGrids();
    } catch (const std::exception& e) {
        file.close();
        throw IoError(detail::concat(path.string(), ": corrupt OpenVDB file (", e.what(), ")"));
    }
    file.close();
    std::ostringstream names;
    openvdb::FloatGrid::Ptr chosen;
    for (const openvdb::GridBase::Ptr& g : *grids) {
        names << (names.tellp() > 0 ? ", " : "") << "'" << g->getName() << "' (" << g->valueType()
              << ")";
        auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
        if (!chosen && f && (gridName.empty() || g->getName() == gridName)) chosen = f;
    }
    CF_CHECK(ConfigError, chosen, path.string(), ": no float grid",
             gridName.empty() ? std::string() : " named '" + gridName + "'",
             "; the file holds: ", names.str().empty() ? std::string("nothing") : names.str());
    CF_CHECK(ConfigError, chosen->transform().isLinear(), path.string(), ": grid '",
             chosen->getName(), "' has a non-affine transform (", chosen->transform().mapType(),
             "); resample it onto a linear transform first");
    CF_CHECK(ConfigError, chosen->activeVoxelCount() > 0, path.string(), ": grid '",
             chosen->getName(), "' has no active voxels");
    std::size_t nonFinite = std::isfinite(chosen->background()) ? 0 : 1;
    for (auto it = chosen->cbeginValueOn(); it; ++it) {
        if (!std::isfinite(*it)) ++nonFinite;
    }
    CF_CHECK(IoError, nonFinite == 0, path.string(), ": grid '", chosen->getName(), "' holds ",
             nonFinite, " NaN or infinite values (background included) [hint: the file is "
             "corrupt or the run that wrote it diverged]");
    LoadedInput in;
    in.grid = chosen;
    in.isLevelSet = chosen->getGridClass() == openvdb::GRID_LEVEL_SET;
    in.description = detail::concat("vdb ", path.string(), " grid '", chosen->getName(), "'");
    in.file = path;
    return in;
}

/// `scene:patches[,n=5,k=1,pitch=1,core=0.3,voxels=N]`: curvature::QuadraticPatches (Fig. 8)
/// sampled as a narrow band (3 voxels each side) with N voxels across its non-flat extent.
LoadedInput loadPatches(const std::string& spec, int voxelsAcross) {
    int n = 5, voxels = voxelsAcross;
    double k = 1.0, pitch = 1.0, core = 0.3;
    std::stringstream ss(spec);
    std::string item;
    std::getline(ss, item, ',');  // "patches"
    while (std::getline(ss, item, ',')) {
        const auto eq = item.find('=');
        CF_CHECK(ConfigError, eq != std::string::npos, "scene:", spec, ": '", item,
                 "' is not key=value (keys: n, k, pitch, core, voxels)");
        const std::string key = item.substr(0, eq), val = item.substr(eq + 1);
        std::size_t used = 0;
        double v = 0.0;
        try {
            v = std::stod(val, &used);
        } catch (const std::exception&) {
            used = 0;
        }
        CF_CHECK(ConfigError, used == val.size() && !val.empty(), "scene:", spec, ": ", key,
                 "='", val, "' is not a number");
        if (key == "n") n = static_cast<int>(v);
        else if (key == "k") k = v;
        else if (key == "pitch") pitch = v;
        else if (key == "core") core = v;
        else if (key == "voxels") voxels = static_cast<int>(v);
        else throw ConfigError(detail::concat("scene:", spec, ": unknown key '", key,
                                              "' (keys: n, k, pitch, core, voxels)"));
    }
    CF_CHECK(ConfigError, voxels >= 8 && voxels <= 4096, "scene:", spec,
             ": voxels must be in [8, 4096], got ", voxels);
    const curvature::QuadraticPatches field(n, k, pitch, core);
    const double e = field.halfExtent(), dx = 2.0 * e / voxels;
    const auto [zlo, zhi] = field.heightRange();
    const int m = static_cast<int>(std::ceil(e / dx)) + 1;
    const openvdb::CoordBBox box(
        openvdb::Coord(-m, -m, static_cast<int>(std::floor(zlo / dx)) - 4),
        openvdb::Coord(m, m, static_cast<int>(std::ceil(zhi / dx)) + 4));
    curvature::SampleOptions so;
    so.bandWidth = 3.0 * dx;
    so.gridName = "patches";
    LoadedInput in;
    in.grid = curvature::sampleField(field, *openvdb::math::Transform::createLinearTransform(dx),
                                     box, so);
    in.isLevelSet = true;
    in.description = detail::concat("scene patches n=", n, " k=", k, " pitch=", pitch,
                                    " core=", core, " voxels=", voxels);
    return in;
}

}  // namespace

LoadedInput loadInput(const std::string& input, const std::string& gridName, int voxelsAcross) {
    CF_CHECK(ConfigError, !input.empty(), "no input given");
    if (input.rfind("scene:", 0) == 0) {
        const std::string spec = input.substr(6);
        if (spec == "patches" || spec.rfind("patches,", 0) == 0) return loadPatches(spec, voxelsAcross);
        LoadedInput in;
        in.grid = levelset::makeScene(spec);
        in.isLevelSet = true;
        in.description = "scene " + levelset::parseSceneSpec(spec).toString();
        return in;
    }
    const fs::path path(input);
    const std::string ext = lowerExtension(path);
    if (ext == ".vdb") return loadVdb(path, gridName);
    if (ext == ".nrrd" || ext == ".nhdr") {
        CF_CHECK(IoError, fs::exists(path), path.string(), ": no such file");
        LoadedInput in;
        in.grid = curvature::readNrrd(path);
        in.isLevelSet = false;
        in.description = "nrrd " + path.string();
        in.file = path;
        return in;
    }
    if (curvature::isNiftiPath(path) || curvature::isInrPath(path)) {
        const bool nifti = curvature::isNiftiPath(path);
        LoadedInput in;
        in.grid = nifti ? curvature::readNiftiVolume(path).grid : curvature::readInrVolume(path).grid;
        in.isLevelSet = false;
        in.description = (nifti ? "nifti " : "inr ") + path.string();
        in.file = path;
        return in;
    }
    if (ext == ".obj" || ext == ".ply" || ext == ".off") {
        LoadedInput in;
        in.grid = levelset::meshToLevelSet(path, voxelsAcross);
        in.isLevelSet = true;
        in.description = detail::concat("mesh ", path.string(), " at ", voxelsAcross,
                                        " voxels across");
        in.file = path;
        return in;
    }
    throw ConfigError(detail::concat(
        input, ": unknown input kind '", ext,
        "' [expected .vdb, .nrrd, .nhdr, .nii, .nii.gz, .inr, .inr.gz, .obj, .ply, .off or "
        "scene:NAME (", [] {
            std::string s;
            for (const auto& n : levelset::sceneNames()) s += (s.empty() ? "" : ", ") + n;
            return s;
        }(), ")]"));
}

openvdb::FloatGrid::Ptr levelSetOf(const LoadedInput& in, double iso, const std::string& inside) {
    if (in.isLevelSet) return in.grid;
    CF_CHECK(ConfigError, inside == "higher" || inside == "lower", "--inside '", inside,
             "': expected lower or higher");
    CF_CHECK(ConfigError, std::isfinite(iso), in.description,
             " is a scalar volume: give --iso V (and --inside lower|higher)");
    openvdb::FloatGrid::Ptr ls = levelset::volumeToLevelSet(*in.grid, iso, inside == "higher");
    if (ls->hasUniformVoxels()) return ls;
    const openvdb::Vec3d vs = ls->voxelSize();
    const double dx = std::min({vs[0], vs[1], vs[2]});
    openvdb::FloatGrid::Ptr cubic = openvdb::FloatGrid::create(ls->background());
    cubic->setTransform(openvdb::math::Transform::createLinearTransform(dx));
    cubic->setGridClass(openvdb::GRID_LEVEL_SET);
    openvdb::tools::resampleToMatch<openvdb::tools::BoxSampler>(*ls, *cubic);
    openvdb::FloatGrid::Ptr out = openvdb::tools::levelSetRebuild(*cubic, 0.0f, 3.0f);
    out->setName(ls->getName());
    return out;
}

}  // namespace curvflow::experiments
