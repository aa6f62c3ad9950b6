// SPDX-License-Identifier: Apache-2.0
#include "levelset/narrow_band.h"

#include <openvdb/tools/LevelSetTracker.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <atomic>
#include <cmath>

#include "curvature/util/error.h"

namespace curvflow::levelset {

namespace {
using Tracker = openvdb::tools::LevelSetTracker<openvdb::FloatGrid>;

void checkLevelSet(const openvdb::FloatGrid& phi) {
    CF_CHECK(ConfigError, phi.getGridClass() == openvdb::GRID_LEVEL_SET,
             "grid '", phi.getName(), "' is not a level set (class ",
             openvdb::GridBase::gridClassToString(phi.getGridClass()),
             ") [hint: convert a scalar volume with volumeToLevelSet(grid, iso, insideHigher)]");
    CF_CHECK(ConfigError, phi.hasUniformVoxels(), "level set '", phi.getName(),
             "' has non-uniform voxels [hint: resample to cubic voxels]");
    CF_CHECK(ConfigError, phi.voxelSize()[0] > 0.0, "level set voxel size must be > 0");
}

void configure(Tracker& tracker, int iterations, bool threaded,
               RenormScheme scheme = RenormScheme::Hjweno5) {
    tracker.setSpatialScheme(scheme == RenormScheme::Second  ? openvdb::math::SECOND_BIAS
                             : scheme == RenormScheme::First ? openvdb::math::FIRST_BIAS
                                                             : openvdb::math::HJWENO5_BIAS);
    tracker.setTemporalScheme(openvdb::math::TVD_RK1);
    tracker.setNormCount(iterations);
    tracker.setGrainSize(threaded ? 1 : 0);
}
}  // namespace

const char* renormSchemeName(RenormScheme scheme) {
    switch (scheme) {
        case RenormScheme::Hjweno5: return "hjweno5";
        case RenormScheme::Second: return "second";
        case RenormScheme::First: return "first";
    }
    return "unknown";
}

RenormScheme parseRenormScheme(const std::string& name) {
    for (RenormScheme s : {RenormScheme::Hjweno5, RenormScheme::Second, RenormScheme::First}) {
        if (name == renormSchemeName(s)) return s;
    }
    throw ConfigError("unknown renormalisation scheme '" + name +
                      "' [hint: hjweno5, second or first]");
}

int bandHalfWidthVoxels(const openvdb::FloatGrid& phi) {
    const double dx = phi.voxelSize()[0];
    return dx > 0.0 ? static_cast<int>(std::lround(std::abs(phi.background()) / dx)) : 0;
}

int requiredHalfWidthVoxels(int reachVoxels) {
    return std::max(kTrackerStencilRadius, 1 + reachVoxels);
}

void requireBand(const openvdb::FloatGrid& phi, int requiredVoxels) {
    const int w = bandHalfWidthVoxels(phi);
    CF_CHECK(ConfigError, w >= requiredVoxels, "band half-width ", w, " voxels < required ",
             requiredVoxels, " (widest stencil in use) [hint: resizeBand(phi, ", requiredVoxels,
             ") or leave EvolverParams::halfWidthVoxels at 0]");
}

void resizeBand(openvdb::FloatGrid& phi, int halfWidthVoxels, bool threaded) {
    checkLevelSet(phi);
    CF_CHECK(ConfigError, halfWidthVoxels >= 1, "band half-width must be >= 1, got ",
             halfWidthVoxels);
    Tracker tracker(phi);
    configure(tracker, 3, threaded);
    tracker.resize(static_cast<openvdb::Index>(halfWidthVoxels));
}

void renormalize(openvdb::FloatGrid& phi, int iterations, bool threaded, RenormScheme scheme) {
    Tracker tracker(phi);
    configure(tracker, std::max(1, iterations), threaded, scheme);
    tracker.track();
}

void renormalizeInPlace(openvdb::FloatGrid& phi, int iterations, bool threaded,
                        RenormScheme scheme) {
    {
        Tracker tracker(phi);
        configure(tracker, std::max(1, iterations), threaded, scheme);
        tracker.normalize();
    }
    const float bg = std::abs(phi.background());
    openvdb::tree::LeafManager<openvdb::FloatTree> leafs(phi.tree());
    auto clamp = [&](const openvdb::tree::LeafManager<openvdb::FloatTree>::LeafRange& r) {
        for (auto leaf = r.begin(); leaf; ++leaf) {
            for (auto it = leaf->beginValueOn(); it; ++it) {
                const float v = *it;
                if (v > bg) it.setValue(bg);
                else if (v < -bg) it.setValue(-bg);
            }
        }
    };
    if (threaded) tbb::parallel_for(leafs.leafRange(), clamp); else clamp(leafs.leafRange());
}

bool allFinite(const openvdb::FloatGrid& phi) {
    if (!std::isfinite(phi.background())) return false;
    for (auto it = phi.cbeginValueOn(); it; ++it) {
        if (!std::isfinite(*it)) return false;
    }
    return true;
}

}  // namespace curvflow::levelset
