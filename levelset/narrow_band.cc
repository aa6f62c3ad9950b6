// SPDX-License-Identifier: Apache-2.0
#include "levelset/narrow_band.h"

#include <openvdb/math/Operators.h>
#include <openvdb/tools/LevelSetTracker.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>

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

namespace {
using Leaf = openvdb::FloatTree::LeafNodeType;
constexpr int kDim = int(Leaf::DIM);  // 8
/// A leaf with a halo of kTrackerStencilRadius voxels on each of its six faces (the edges and
/// corners of the block are never read: the upwind stencils are axis-aligned).
constexpr int kPad = kTrackerStencilRadius;
constexpr int kPadDim = kDim + 2 * kPad;  // 14
constexpr int kPadStride[3] = {kPadDim * kPadDim, kPadDim, 1};

/// OpenVDB's stencil interface (getValue<i, j, k>()) over a padded leaf block, so that
/// math::ISGradientNormSqrd, OpenVDB's own upwind gradients, run unchanged on it.
struct PaddedStencil {
    using ValueType = float;
    const float* center;
    template <int i, int j, int k>
    float getValue() const {
        return center[i * kPadStride[0] + j * kPadStride[1] + k * kPadStride[2]];
    }
};

/// Copy leaf `n` and the first kPad layers of its six face neighbours into `pad`. A missing
/// neighbour leaf is a tile: every voxel there has the tile's value, which is what a tree
/// accessor returns for it.
void fillPadded(const Leaf& leaf, openvdb::tree::ValueAccessor<const openvdb::FloatTree>& acc,
                float* pad) {
    const float* src = leaf.buffer().data();
    for (int x = 0; x < kDim; ++x) {
        for (int y = 0; y < kDim; ++y) {
            std::memcpy(pad + (x + kPad) * kPadStride[0] + (y + kPad) * kPadStride[1] + kPad,
                        src + x * kDim * kDim + y * kDim, sizeof(float) * kDim);
        }
    }
    const openvdb::Coord origin = leaf.origin();
    for (int a = 0; a < 3; ++a) {
        const int b = (a + 1) % 3, c = (a + 2) % 3;  // the face's two in-plane axes
        const int leafStride[3] = {kDim * kDim, kDim, 1};
        for (int side = 0; side < 2; ++side) {
            openvdb::Coord o = origin;
            o[a] += side ? kDim : -kDim;
            const Leaf* other = acc.probeConstLeaf(o);
            const float tile = other ? 0.0f : acc.getValue(o);
            for (int layer = 0; layer < kPad; ++layer) {
                // padded coordinate along a, and the neighbour's local coordinate there
                const int pa = side ? kPad + kDim + layer : kPad - 1 - layer;
                const int la = side ? layer : kDim - 1 - layer;
                for (int u = 0; u < kDim; ++u) {
                    for (int v = 0; v < kDim; ++v) {
                        float* dst = pad + pa * kPadStride[a] + (u + kPad) * kPadStride[b] +
                                     (v + kPad) * kPadStride[c];
                        *dst = other ? other->buffer().data()[la * leafStride[a] +
                                                              u * leafStride[b] + v * leafStride[c]]
                                     : tile;
                    }
                }
            }
        }
    }
}

/// One explicit Euler step of the tracker's Eikonal equation at every active voxel
/// (LevelSetTracker::Normalizer::eval with TVD_RK1, the same expressions in the same types),
/// values written to `out` in leaf order, voxel order within a leaf.
template <openvdb::math::BiasedGradientScheme Scheme>
void eikonalStep(openvdb::tree::LeafManager<openvdb::FloatTree>& leafs,
                 const openvdb::FloatTree& tree, const BigVector<std::size_t>& first,
                 float dx, bool threaded, float* out) {
    using Gradient = openvdb::math::ISGradientNormSqrd<Scheme>;
    const float dt = dx * 0.3f;  // the tracker's dt for TVD_RK1
    const float invDx = 1.0f / dx;
    auto run = [&](const tbb::blocked_range<std::size_t>& r) {
        openvdb::tree::ValueAccessor<const openvdb::FloatTree> acc(tree);
        alignas(64) float pad[kPadDim * kPadDim * kPadDim];
        for (std::size_t n = r.begin(); n != r.end(); ++n) {
            if (first[n + 1] == first[n]) continue;
            const Leaf& leaf = leafs.leaf(n);
            fillPadded(leaf, acc, pad);
            float* o = out + first[n];
            for (auto it = leaf.getValueMask().beginOn(); it; ++it) {
                const openvdb::Index pos = it.pos();
                const int x = int(pos >> 6), y = int((pos >> 3) & 7), z = int(pos & 7);
                const PaddedStencil s{pad + (x + kPad) * kPadStride[0] +
                                      (y + kPad) * kPadStride[1] + (z + kPad)};
                const float normSqGradPhi = Gradient::result(s);
                const float phi0 = s.getValue<0, 0, 0>();
                float v = phi0 / (openvdb::math::Sqrt(openvdb::math::Pow2(phi0) + normSqGradPhi) +
                                  openvdb::math::Tolerance<float>::value());
                v = phi0 - dt * v * (openvdb::math::Sqrt(normSqGradPhi) * invDx - 1.0f);
                *o++ = v;
            }
        }
    };
    const tbb::blocked_range<std::size_t> range(0, leafs.leafCount(), 4);
    if (threaded) tbb::parallel_for(range, run); else run(range);
}
}  // namespace

void renormalizeInPlace(openvdb::FloatGrid& phi, int iterations, bool threaded,
                        RenormScheme scheme, RenormScratch* scratch) {
    RenormScratch local;
    RenormScratch& sc = scratch ? *scratch : local;
    openvdb::tree::LeafManager<openvdb::FloatTree> leafs(phi.tree());
    const std::size_t nLeafs = leafs.leafCount();
    sc.first.resize(nLeafs + 1);
    sc.first[0] = 0;
    for (std::size_t n = 0; n < nLeafs; ++n) {
        sc.first[n + 1] = sc.first[n] + leafs.leaf(n).onVoxelCount();
    }
    if (sc.values.size() < sc.first[nLeafs]) sc.values.resize(sc.first[nLeafs]);
    const float dx = static_cast<float>(phi.voxelSize()[0]);
    const float bg = std::abs(phi.background());
    for (int k = 0, e = std::max(1, iterations); k < e; ++k) {
        switch (scheme) {
            case RenormScheme::Hjweno5:
                eikonalStep<openvdb::math::HJWENO5_BIAS>(leafs, phi.tree(), sc.first, dx,
                                                         threaded, sc.values.data());
                break;
            case RenormScheme::Second:
                eikonalStep<openvdb::math::SECOND_BIAS>(leafs, phi.tree(), sc.first, dx,
                                                        threaded, sc.values.data());
                break;
            case RenormScheme::First:
                eikonalStep<openvdb::math::FIRST_BIAS>(leafs, phi.tree(), sc.first, dx, threaded,
                                                       sc.values.data());
                break;
        }
        // Write back once every leaf has read its neighbours' old values; after the last
        // iteration clamp to +-background as well.
        const bool last = k + 1 == e;
        auto store = [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t n = r.begin(); n != r.end(); ++n) {
                Leaf& leaf = leafs.leaf(n);
                float* data = leaf.buffer().data();
                const float* v = sc.values.data() + sc.first[n];
                for (auto it = leaf.getValueMask().beginOn(); it; ++it, ++v) {
                    // (a NaN stays a NaN: the run reports it as diverged)
                    data[it.pos()] = !last ? *v : *v > bg ? bg : *v < -bg ? -bg : *v;
                }
            }
        };
        const tbb::blocked_range<std::size_t> range(0, nLeafs, 8);
        if (threaded) tbb::parallel_for(range, store); else store(range);
    }
}

void renormalizeInPlaceByTracker(openvdb::FloatGrid& phi, int iterations, bool threaded,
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
