// SPDX-License-Identifier: Apache-2.0
#include "levelset/narrow_band.h"

#include <openvdb/math/Operators.h>
#include <openvdb/tools/LevelSetTracker.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include "curvature/util/error.h"
#include "curvature/util/lanes.h"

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

void renormalizeByTracker(openvdb::FloatGrid& phi, int iterations, bool threaded,
                          RenormScheme scheme) {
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
    constexpr int kLeafStride[3] = {kDim * kDim, kDim, 1};
    for (int a = 0; a < 3; ++a) {
        for (int side = 0; side < 2; ++side) {
            openvdb::Coord o = origin;
            o[a] += side ? kDim : -kDim;
            const Leaf* other = acc.probeConstLeaf(o);
            const float tile = other ? 0.0f : acc.getValue(o);
            const float* nb = other ? other->buffer().data() : nullptr;
            for (int layer = 0; layer < kPad; ++layer) {
                // padded coordinate along a, and the neighbour's local coordinate there
                const int pa = side ? kPad + kDim + layer : kPad - 1 - layer;
                const int la = side ? layer : kDim - 1 - layer;
                float* plane = pad + pa * kPadStride[a];
                const float* from = nb ? nb + la * kLeafStride[a] : nullptr;
                if (a < 2) {
                    // x and y faces: the layer is 8 runs of 8 voxels along z, contiguous in
                    // the leaf and in the block
                    const int u = a == 0 ? 1 : 0;  // the other in-plane axis (y or x)
                    for (int w = 0; w < kDim; ++w) {
                        float* dst = plane + (w + kPad) * kPadStride[u] + kPad;
                        if (from) {
                            std::memcpy(dst, from + w * kLeafStride[u], sizeof(float) * kDim);
                        } else {
                            std::fill(dst, dst + kDim, tile);
                        }
                    }
                } else {
                    for (int x = 0; x < kDim; ++x) {  // z faces: one voxel per (x, y)
                        for (int y = 0; y < kDim; ++y) {
                            plane[(x + kPad) * kPadStride[0] + (y + kPad) * kPadStride[1]] =
                                from ? from[x * kLeafStride[0] + y * kLeafStride[1]] : tile;
                        }
                    }
                }
            }
        }
    }
}

using simd::D8;
using simd::F8;

/// The tracker's upwind |grad phi|^2 (math::ISGradientNormSqrd<Scheme> on a padded leaf) for
/// the eight voxels of a row whose values start at `c`, lane by lane: the same expressions
/// in the same types and order as OpenVDB's scalar templates (D1<FD_/BD_1ST, _2ND, _HJWENO5>,
/// math::WENO5 with its float/double promotions, GodunovsNormSqrd with std::max/min), so the
/// same bits (tested against LevelSetTracker) in either instantiation: this source is listed
/// in curvflow_exact_fp() (CMakeLists.txt), compiled with -ffp-contract=off.
template <class Isa>
struct RowEikonal {
    /// std::max(a, b) and std::min(a, b) lane by lane.
    CURVFLOW_INLINE static F8 max(F8 a, F8 b) {
        return simd::blend<Isa>(simd::lt<Isa>(a, b), b, a);
    }
    CURVFLOW_INLINE static F8 min(F8 a, F8 b) {
        return simd::blend<Isa>(simd::lt<Isa>(b, a), b, a);
    }

    /// math::WENO5(v1 .. v5) with its default scale2 = 0.01f.
    CURVFLOW_INLINE static F8 weno5(F8 v1, F8 v2, F8 v3, F8 v4, F8 v5) {
        using simd::toDouble;
        const double C = 13.0 / 12.0;
        const double eps = 1.0e-6 * static_cast<double>(0.01f);
        const F8 a1 = v1 - 2.0f * v2 + v3, a2 = v2 - 2.0f * v3 + v4, a3 = v3 - 2.0f * v4 + v5;
        const D8 b1 = toDouble(v1 - 4.0f * v2) + 3.0 * toDouble(v3);
        const F8 b2f = v2 - v4;
        const D8 b3 = 3.0 * toDouble(v3) - toDouble(4.0f * v4) + toDouble(v5);
        const D8 s1 = C * toDouble(a1 * a1) + 0.25 * (b1 * b1) + eps;
        const D8 s2 = C * toDouble(a2 * a2) + 0.25 * toDouble(b2f * b2f) + eps;
        const D8 s3 = C * toDouble(a3 * a3) + 0.25 * (b3 * b3) + eps;
        const D8 A1 = 0.1 / (s1 * s1), A2 = 0.6 / (s2 * s2), A3 = 0.3 / (s3 * s3);
        const D8 w1 = toDouble(v1), w2 = toDouble(v2), w3 = toDouble(v3), w4 = toDouble(v4),
                 w5 = toDouble(v5);
        const D8 num = A1 * (2.0 * w1 - 7.0 * w2 + 11.0 * w3) + A2 * (5.0 * w3 - w2 + 2.0 * w4) +
                       A3 * (2.0 * w3 + 5.0 * w4 - w5);
        const F8 numF = simd::toFloat(num);
        return simd::toFloat(toDouble(numF) / (6.0 * (A1 + A2 + A3)));
    }

    /// Forward (up) and backward (down) one-sided derivatives along the axis of stride `st`.
    template <openvdb::math::BiasedGradientScheme Scheme>
    CURVFLOW_INLINE static void oneSided(const float* c, int st, F8& up, F8& down) {
        using simd::loadF8;
        if constexpr (Scheme == openvdb::math::FIRST_BIAS) {
            const F8 p0 = loadF8(c);
            up = loadF8(c + st) - p0;       // D1<FD_1ST>: xp1 - xp0
            down = -(loadF8(c - st) - p0);  // D1<BD_1ST>: -(xm1 - xm0)
        } else if constexpr (Scheme == openvdb::math::SECOND_BIAS) {
            const F8 p0 = loadF8(c);
            // D1<FD_2ND>::difference(xp2, xp1, xp0) = 2 xp1 - (0.5 xp2 + 1.5 xp0); BD: minus
            // the same of (xm2, xm1, xm0)
            up = 2.0f * loadF8(c + st) - (0.5f * loadF8(c + 2 * st) + 1.5f * p0);
            down = -(2.0f * loadF8(c - st) - (0.5f * loadF8(c - 2 * st) + 1.5f * p0));
        } else {
            static_assert(Scheme == openvdb::math::HJWENO5_BIAS, "no row kernel for this scheme");
            F8 v[7];  // v[k] = phi at c + (k - 3) st
            for (int k = 0; k < 7; ++k) v[k] = loadF8(c + (k - 3) * st);
            // D1<FD_HJWENO5>(xp3, xp2, xp1, xp0, xm1, xm2) = WENO5(xp3-xp2, xp2-xp1, xp1-xp0,
            // xp0-xm1, xm1-xm2); D1<BD_HJWENO5>(xm3, xm2, xm1, xm0, xp1, xp2) = -the same.
            up = weno5(v[6] - v[5], v[5] - v[4], v[4] - v[3], v[3] - v[2], v[2] - v[1]);
            down = -weno5(v[0] - v[1], v[1] - v[2], v[2] - v[3], v[3] - v[4], v[4] - v[5]);
        }
    }

    template <openvdb::math::BiasedGradientScheme Scheme>
    CURVFLOW_INLINE static F8 normSqGrad(const float* c, const int (&stride)[3]) {
        const F8 zero = {0, 0, 0, 0, 0, 0, 0, 0};
        const simd::I8 outside = simd::gt<Isa>(simd::loadF8(c), zero);
        F8 lenOut = zero, lenIn = zero;
        for (int a = 0; a < 3; ++a) {
            F8 up, down;
            oneSided<Scheme>(c, stride[a], up, down);
            const F8 om = max(down, zero), op = min(up, zero);
            const F8 im = min(down, zero), ip = max(up, zero);
            const F8 o = max(om * om, op * op), i = max(im * im, ip * ip);
            lenOut = a == 0 ? o : lenOut + o;
            lenIn = a == 0 ? i : lenIn + i;
        }
        return simd::blend<Isa>(outside, lenOut, lenIn);
    }
};

/// One explicit Euler step of the tracker's Eikonal equation (LevelSetTracker::Normalizer::
/// eval with TVD_RK1, the same expressions in the same types) for one leaf, a z-row of eight
/// voxels at a time: v = phi0 - dt (phi0 / (sqrt(phi0^2 + |grad phi|^2) + tol))
/// (sqrt(|grad phi|^2) / dx - 1); the active voxels' values are written to `o` in voxel order.
template <openvdb::math::BiasedGradientScheme Scheme, class Isa>
CURVFLOW_INLINE void eikonalLeafKernel(const Leaf& leaf, const float* pad, float dt, float invDx,
                                       float* o) {
    const int stride[3] = {kPadStride[0], kPadStride[1], kPadStride[2]};
    const F8 tol = simd::splatF8(openvdb::math::Tolerance<float>::value());
    const F8 one = simd::splatF8(1.0f), vdt = simd::splatF8(dt), vinv = simd::splatF8(invDx);
    const auto& mask = leaf.getValueMask();
    for (int row = 0; row < 64; ++row) {
        const unsigned active =
            unsigned(mask.template getWord<std::uint64_t>(row >> 3) >> (8 * (row & 7))) & 0xffu;
        if (active == 0) continue;
        const int x = row >> 3, y = row & 7;
        const float* c = pad + (x + kPad) * kPadStride[0] + (y + kPad) * kPadStride[1] + kPad;
        const F8 normSq = RowEikonal<Isa>::template normSqGrad<Scheme>(c, stride);
        const F8 phi0 = simd::loadF8(c);
        F8 v = phi0 / (simd::sqrt(phi0 * phi0 + normSq) + tol);
        v = phi0 - vdt * v * (simd::sqrt(normSq) * vinv - one);
        for (unsigned bits = active; bits; bits &= bits - 1) *o++ = v[__builtin_ctz(bits)];
    }
}

template <openvdb::math::BiasedGradientScheme Scheme>
void eikonalLeafPlain(const Leaf& leaf, const float* pad, float dt, float invDx, float* o) {
    eikonalLeafKernel<Scheme, simd::Plain>(leaf, pad, dt, invDx, o);
}
#if CURVFLOW_X86
template <openvdb::math::BiasedGradientScheme Scheme>
CURVFLOW_TARGET_AVX2 void eikonalLeafAvx2(const Leaf& leaf, const float* pad, float dt,
                                          float invDx, float* o) {
    eikonalLeafKernel<Scheme, simd::Avx2>(leaf, pad, dt, invDx, o);
}
#endif

/// One explicit Euler step of the tracker's Eikonal equation at every active voxel, values
/// written to `out` in leaf order, voxel order within a leaf; the instruction set read once.
template <openvdb::math::BiasedGradientScheme Scheme>
void eikonalStep(openvdb::tree::LeafManager<openvdb::FloatTree>& leafs,
                 const openvdb::FloatTree& tree, const BigVector<std::size_t>& first,
                 float dx, bool threaded, float* out) {
    const float dt = dx * 0.3f;  // the tracker's dt for TVD_RK1
    const float invDx = 1.0f / dx;
    void (*leafStep)(const Leaf&, const float*, float, float, float*) = eikonalLeafPlain<Scheme>;
#if CURVFLOW_X86
    if (simd::avx2()) leafStep = eikonalLeafAvx2<Scheme>;
#endif
    auto run = [&](const tbb::blocked_range<std::size_t>& r) {
        openvdb::tree::ValueAccessor<const openvdb::FloatTree> acc(tree);
        alignas(64) float pad[kPadDim * kPadDim * kPadDim];
        for (std::size_t n = r.begin(); n != r.end(); ++n) {
            if (first[n + 1] == first[n]) continue;
            const Leaf& leaf = leafs.leaf(n);
            fillPadded(leaf, acc, pad);
            leafStep(leaf, pad, dt, invDx, out + first[n]);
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
                const auto& mask = leaf.getValueMask();
                for (openvdb::Index w = 0; w < Leaf::NodeMaskType::WORD_COUNT; ++w) {
                    for (std::uint64_t bits = mask.template getWord<std::uint64_t>(w); bits;
                         bits &= bits - 1, ++v) {
                        // (a NaN stays a NaN: the run reports it as diverged)
                        data[64 * w + openvdb::Index(__builtin_ctzll(bits))] =
                            !last ? *v : *v > bg ? bg : *v < -bg ? -bg : *v;
                    }
                }
            }
        };
        const tbb::blocked_range<std::size_t> range(0, nLeafs, 8);
        if (threaded) tbb::parallel_for(range, store); else store(range);
    }
}

void renormalize(openvdb::FloatGrid& phi, int iterations, bool threaded, RenormScheme scheme,
                 RenormScratch* scratch) {
    checkLevelSet(phi);
    // 1. LevelSetTracker::track's dilation: one face layer, new voxels keep their inactive
    //    value (+-background), tiles are left alone.
    {
        openvdb::tree::LeafManager<openvdb::FloatTree> leafs(phi.tree());
        openvdb::tools::dilateActiveValues(leafs, 1, openvdb::tools::NN_FACE,
                                           openvdb::tools::IGNORE_TILES, threaded);
    }
    // 2. Its normalize, by the in-place iterations (the same bits), whose final clamp to
    //    +-background changes nothing the trim below keeps.
    renormalizeInPlace(phi, iterations, threaded, scheme, scratch);
    // 3. Its prune: trim (TrimMode::kAll) the voxels at or beyond +-background to inactive
    //    +-background, then drop the leaves left without active voxels.
    const float gamma = phi.background();
    openvdb::tree::LeafManager<openvdb::FloatTree> leafs(phi.tree());
    auto trim = [&](const openvdb::tree::LeafManager<openvdb::FloatTree>::LeafRange& r) {
        for (auto leaf = r.begin(); leaf; ++leaf) {
            for (auto it = leaf->beginValueOn(); it; ++it) {
                const float v = *it;
                if (v <= -gamma) {
                    leaf->setValueOff(it.pos(), -gamma);
                } else if (v >= gamma) {
                    leaf->setValueOff(it.pos(), gamma);
                }
            }
        }
    };
    if (threaded) tbb::parallel_for(leafs.leafRange(), trim); else trim(leafs.leafRange());
    openvdb::tools::pruneLevelSet(phi.tree(), threaded);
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

float nearestEdgeDistance(const openvdb::FloatGrid& phi, bool threaded) {
    static_assert(kDim == 8, "a mask word is one x-slice (y * 8 + z) of an 8^3 leaf");
    constexpr std::uint64_t kZ0 = 0x0101010101010101ull, kZ7 = kZ0 << 7;
    openvdb::tree::LeafManager<const openvdb::FloatTree> leafs(phi.tree());
    using Range = openvdb::tree::LeafManager<const openvdb::FloatTree>::LeafRange;
    auto body = [&](const Range& range, float nearest) {
        openvdb::tree::ValueAccessor<const openvdb::FloatTree> acc(phi.tree());
        for (auto leaf = range.begin(); leaf; ++leaf) {
            const auto& mask = leaf->getValueMask();
            // the mask words of the leaf and of its six face neighbours (-x, +x, -y, +y, -z,
            // +z): an absent leaf is a tile, all active or all inactive
            std::uint64_t a[8], nb[6][8];
            for (int x = 0; x < 8; ++x) {
                a[x] = mask.template getWord<std::uint64_t>(openvdb::Index(x));
            }
            for (int f = 0; f < 6; ++f) {
                openvdb::Coord o = leaf->origin();
                o[f / 2] += f % 2 ? kDim : -kDim;
                if (const Leaf* n = acc.probeConstLeaf(o)) {
                    const auto& m = n->getValueMask();
                    for (int x = 0; x < 8; ++x) {
                        nb[f][x] = m.template getWord<std::uint64_t>(openvdb::Index(x));
                    }
                } else {
                    const std::uint64_t all = acc.isValueOn(o) ? ~std::uint64_t(0) : 0;
                    for (int x = 0; x < 8; ++x) nb[f][x] = all;
                }
            }
            const float* v = leaf->buffer().data();
            for (int x = 0; x < 8; ++x) {
                // bit (y, z): whether that voxel's neighbour along each direction is active
                const std::uint64_t xm = x > 0 ? a[x - 1] : nb[0][7];
                const std::uint64_t xp = x < 7 ? a[x + 1] : nb[1][0];
                const std::uint64_t ym = (a[x] << 8) | (nb[2][x] >> 56);
                const std::uint64_t yp = (a[x] >> 8) | (nb[3][x] << 56);
                const std::uint64_t zm = ((a[x] << 1) & ~kZ0) | ((nb[4][x] >> 7) & kZ0);
                const std::uint64_t zp = ((a[x] >> 1) & ~kZ7) | ((nb[5][x] << 7) & kZ7);
                for (std::uint64_t edge = a[x] & ~(xm & xp & ym & yp & zm & zp); edge;
                     edge &= edge - 1) {
                    nearest = std::min(nearest, std::abs(v[64 * x + __builtin_ctzll(edge)]));
                }
            }
        }
        return nearest;
    };
    const float none = std::numeric_limits<float>::infinity();
    if (!threaded) return body(leafs.leafRange(), none);
    return tbb::parallel_reduce(
        leafs.leafRange(), none, body, [](float p, float q) { return std::min(p, q); });
}

bool allFinite(const openvdb::FloatGrid& phi) {
    if (!std::isfinite(phi.background())) return false;
    for (auto it = phi.cbeginValueOn(); it; ++it) {
        if (!std::isfinite(*it)) return false;
    }
    return true;
}

}  // namespace curvflow::levelset
