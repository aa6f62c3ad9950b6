// SPDX-License-Identifier: Apache-2.0
#include "experiments/common/inputs.h"

#include <openvdb/io/File.h>
#include <openvdb/tools/GridTransformer.h>
#include <openvdb/tools/LevelSetRebuild.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <sstream>

#include "curvature/util/error.h"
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
    LoadedInput in;
    in.grid = chosen;
    in.isLevelSet = chosen->getGridClass() == openvdb::GRID_LEVEL_SET;
    in.description = detail::concat("vdb ", path.string(), " grid '", chosen->getName(), "'");
    in.file = path;
    return in;
}

}  // namespace

LoadedInput loadInput(const std::string& input, const std::string& gridName, int voxelsAcross) {
    CF_CHECK(ConfigError, !input.empty(), "no input given");
    if (input.rfind("scene:", 0) == 0) {
        const std::string spec = input.substr(6);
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
        "' [expected .vdb, .nrrd, .nhdr, .obj, .ply, .off or scene:NAME (", [] {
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
