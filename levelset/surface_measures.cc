// SPDX-License-Identifier: Apache-2.0
#include "levelset/surface_measures.h"

#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace curvflow::levelset {

namespace {
/// phi around one leaf: the buffers of the leaf and its 26 neighbours, or the constant value
/// of a neighbour block that is a tile, so that a 3x3x3 neighbourhood of any of its voxels is
/// 27 direct reads instead of 27 tree lookups.
class LeafNeighbourhood {
public:
    using Leaf = openvdb::FloatTree::LeafNodeType;
    static constexpr int kDim = int(Leaf::DIM);

    template <class AccT>
    void moveTo(AccT& acc, const openvdb::Coord& origin) {
        int k = 0;
        for (int x = -1; x <= 1; ++x) {
            for (int y = -1; y <= 1; ++y) {
                for (int z = -1; z <= 1; ++z, ++k) {
                    const openvdb::Coord o = origin.offsetBy(x * kDim, y * kDim, z * kDim);
                    const Leaf* leaf = acc.probeConstLeaf(o);
                    mData[k] = leaf ? leaf->buffer().data() : nullptr;
                    mConstant[k] = leaf ? 0.f : acc.getValue(o);
                }
            }
        }
    }
    /// Value at leaf-local coordinates x, y, z in [-1, kDim].
    __attribute__((always_inline)) float operator()(int x, int y, int z) const {
        const int k = 9 * ((x >> 3) + 1) + 3 * ((y >> 3) + 1) + ((z >> 3) + 1);
        const float* d = mData[k];
        return d ? d[((x & 7) << 6) | ((y & 7) << 3) | (z & 7)] : mConstant[k];
    }

private:
    static_assert(Leaf::LOG2DIM == 3, "the index arithmetic assumes 8^3 leaves");
    const float* mData[27];
    float mConstant[27];
};

/// Gradient and Hessian of phi by central differences (index units) at leaf-local x, y, z,
/// read through `v(x, y, z)`.
template <class ReadT>
inline void centralDerivatives(const ReadT& v, int x, int y, int z, double g[3], double h[6]) {
    const double c = v(x, y, z);
    const double xm = v(x - 1, y, z), xp = v(x + 1, y, z);
    const double ym = v(x, y - 1, z), yp = v(x, y + 1, z);
    const double zm = v(x, y, z - 1), zp = v(x, y, z + 1);
    g[0] = 0.5 * (xp - xm);
    g[1] = 0.5 * (yp - ym);
    g[2] = 0.5 * (zp - zm);
    h[0] = xp - 2.0 * c + xm;  // xx
    h[1] = yp - 2.0 * c + ym;  // yy
    h[2] = zp - 2.0 * c + zm;  // zz
    h[3] = 0.25 * (double(v(x + 1, y + 1, z)) - v(x + 1, y - 1, z) - v(x - 1, y + 1, z) +
                   v(x - 1, y - 1, z));  // xy
    h[4] = 0.25 * (double(v(x + 1, y, z + 1)) - v(x + 1, y, z - 1) - v(x - 1, y, z + 1) +
                   v(x - 1, y, z - 1));  // xz
    h[5] = 0.25 * (double(v(x, y + 1, z + 1)) - v(x, y + 1, z - 1) - v(x, y - 1, z + 1) +
                   v(x, y - 1, z - 1));  // yz
}

/// Reads of a voxel whose 3x3x3 neighbourhood lies inside its own leaf.
struct InLeaf {
    const float* d;
    float operator()(int x, int y, int z) const { return d[(x << 6) | (y << 3) | z]; }
};

#pragma GCC diagnostic ignored "-Wpsabi"  // V4 never crosses a non-inlined call
/// Four doubles, lane by lane (GCC/Clang vector extension).
typedef double V4 __attribute__((vector_size(32)));

/// The curvature terms of four voxels: |g|^2 and |g| (index units), kappa (world units) and
/// kappa^2 - 2 K (before the clamp at 0). Every lane computes exactly the scalar formulas
/// in the scalar order: kappa = (|g|^2 tr H - g.H.g) / |g|^3, K = g.adj(H).g / |g|^4
/// (DESIGN.md). This file is compiled with -ffp-contract=off.
struct Terms4 {
    V4 g2, len, kappa, t;
};
__attribute__((always_inline)) inline void curvatureTerms(const V4 (&d)[3], const V4 (&h)[6],
                                                          double invDx, Terms4& out) {
    const V4 g2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    const V4 hxx = h[0], hyy = h[1], hzz = h[2], hxy = h[3], hxz = h[4], hyz = h[5];
    const V4 gHg = d[0] * (hxx * d[0] + hxy * d[1] + hxz * d[2]) +
                   d[1] * (hxy * d[0] + hyy * d[1] + hyz * d[2]) +
                   d[2] * (hxz * d[0] + hyz * d[1] + hzz * d[2]);
    const V4 adj[6] = {hyy * hzz - hyz * hyz, hxx * hzz - hxz * hxz, hxx * hyy - hxy * hxy,
                       hxz * hyz - hxy * hzz, hxy * hyz - hxz * hyy, hxy * hxz - hxx * hyz};
    const V4 gAg = adj[0] * d[0] * d[0] + adj[1] * d[1] * d[1] + adj[2] * d[2] * d[2] +
                   2.0 * (adj[3] * d[0] * d[1] + adj[4] * d[0] * d[2] + adj[5] * d[1] * d[2]);
    const V4 len = {std::sqrt(g2[0]), std::sqrt(g2[1]), std::sqrt(g2[2]), std::sqrt(g2[3])};
    const V4 kappa = (g2 * (hxx + hyy + hzz) - gHg) / (g2 * len) * invDx;
    const V4 gauss = gAg / (g2 * g2) * invDx * invDx;
    out.g2 = g2;
    out.len = len;
    out.kappa = kappa;
    out.t = kappa * kappa - 2.0 * gauss;
}

void curvatureTermsPlain(const V4 (&d)[3], const V4 (&h)[6], double invDx, Terms4& out) {
    curvatureTerms(d, h, invDx, out);
}
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
__attribute__((target("avx2"))) void curvatureTermsAvx2(const V4 (&d)[3], const V4 (&h)[6],
                                                        double invDx, Terms4& out) {
    curvatureTerms(d, h, invDx, out);
}
using TermsFn = void (*)(const V4 (&)[3], const V4 (&)[6], double, Terms4&);
TermsFn termsFunction() {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") ? curvatureTermsAvx2 : curvatureTermsPlain;
}
#else
using TermsFn = void (*)(const V4 (&)[3], const V4 (&)[6], double, Terms4&);
TermsFn termsFunction() { return curvatureTermsPlain; }
#endif

struct LeafSums {
    double area = 0, xdotn = 0, energy = 0, kappa = 0;
    std::size_t band = 0, interface = 0;
    bool finite = true;
};
}  // namespace

SurfaceMeasures measureSurface(const openvdb::FloatGrid& phi, bool threaded) {
    using LeafManager = openvdb::tree::LeafManager<const openvdb::FloatTree>;
    LeafManager leafs(phi.tree());
    std::vector<LeafSums> sums(leafs.leafCount());
    const double dx = phi.voxelSize()[0], dx3 = dx * dx * dx;
    const double eps = 1.5 * dx;  // smeared-delta half-width
    const double kPi = 3.14159265358979323846;
    const openvdb::math::Transform& xform = phi.transform();

    const double invDx = 1.0 / dx;
    // Index-to-world without a virtual call per voxel when the map is affine (it always is
    // for the level sets built here; a frustum map falls back to the transform).
    const bool linear = xform.isLinear();
    const openvdb::Mat4d toWorld =
        linear ? xform.baseMap()->getAffineMap()->getConstMat4() : openvdb::Mat4d::identity();
    static const TermsFn terms = termsFunction();
    // Per leaf: count, then take the voxels within the smeared delta's support in groups of
    // four (derivatives read scalar, curvature terms four at a time), then add their terms
    // one voxel at a time in voxel order.
    auto body = [&](const tbb::blocked_range<std::size_t>& r) {
        openvdb::tree::ValueAccessor<const openvdb::FloatTree> acc(phi.tree());
        LeafNeighbourhood v;
        openvdb::Index pos[4];
        double val[4];
        for (std::size_t n = r.begin(); n != r.end(); ++n) {
            LeafSums s;
            const auto& leaf = leafs.leaf(n);
            const float* data = leaf.buffer().data();
            bool moved = false;
            int count = 0;
            auto flush = [&] {
                V4 d[3], h[6];
                for (int l = 0; l < 4; ++l) {
                    double dl[3] = {0.0, 0.0, 0.0}, hl[6] = {0, 0, 0, 0, 0, 0};
                    if (l < count) {
                        const openvdb::Coord c = LeafNeighbourhood::Leaf::offsetToLocalCoord(pos[l]);
                        const int x = c[0], y = c[1], z = c[2];
                        if (x >= 1 && x <= 6 && y >= 1 && y <= 6 && z >= 1 && z <= 6) {
                            centralDerivatives(InLeaf{data}, x, y, z, dl, hl);
                        } else {
                            if (!moved) {
                                v.moveTo(acc, leaf.origin());
                                moved = true;
                            }
                            centralDerivatives(v, x, y, z, dl, hl);
                        }
                    }
                    for (int a = 0; a < 3; ++a) d[a][l] = dl[a];
                    for (int a = 0; a < 6; ++a) h[a][l] = hl[a];
                }
                Terms4 t;
                terms(d, h, invDx, t);
                for (int l = 0; l < count; ++l) {
                    const double g2 = t.g2[l];
                    const double gn = t.len[l] * invDx;  // |grad phi|, world units
                    if (!(g2 > 0.0) || !std::isfinite(gn)) continue;
                    const double p = val[l], kappa = t.kappa[l];
                    // Smeared delta: (1 + cos(pi phi / eps)) / (2 eps); dA = delta |grad phi| dV.
                    const double w = (1.0 + std::cos(kPi * p / eps)) / (2.0 * eps) * dx3;
                    const double kT2 = std::max(0.0, t.t[l]);
                    if (!std::isfinite(kT2)) {
                        s.finite = false;
                        continue;
                    }
                    const openvdb::Vec3d ijk = leaf.offsetToGlobalCoord(pos[l]).asVec3d();
                    const openvdb::Vec3d x = linear ? toWorld.transform(ijk) : xform.indexToWorld(ijk);
                    const openvdb::Vec3d grad(d[0][l] * invDx, d[1][l] * invDx, d[2][l] * invDx);
                    s.area += w * gn;
                    s.xdotn += w * x.dot(grad);
                    s.energy += w * gn * kT2;
                    s.kappa += w * gn * kappa;
                }
                count = 0;
            };
            // The active voxels in offset order, straight from the value mask's words.
            const auto& mask = leaf.getValueMask();
            for (openvdb::Index w = 0; w < LeafNeighbourhood::Leaf::NodeMaskType::WORD_COUNT; ++w) {
                for (std::uint64_t word = mask.template getWord<std::uint64_t>(w); word;
                     word &= word - 1) {
                    const openvdb::Index at = 64 * w + openvdb::Index(__builtin_ctzll(word));
                    ++s.band;
                    const double p = data[at];
                    if (!std::isfinite(p)) { s.finite = false; continue; }
                    if (std::abs(p) < dx) ++s.interface;
                    if (std::abs(p) >= eps) continue;
                    pos[count] = at;
                    val[count] = p;
                    if (++count == 4) flush();
                }
            }
            if (count > 0) flush();
            sums[n] = s;
        }
    };
    const tbb::blocked_range<std::size_t> range(0, leafs.leafCount(), 8);
    if (threaded) tbb::parallel_for(range, body); else body(range);

    SurfaceMeasures m;
    double kappaSum = 0.0, xdotn = 0.0;
    for (const LeafSums& s : sums) {  // leaf order: thread-count independent
        m.area += s.area;
        xdotn += s.xdotn;
        m.energy += s.energy;
        kappaSum += s.kappa;
        m.bandVoxels += s.band;
        m.interfaceVoxels += s.interface;
        m.finite = m.finite && s.finite;
    }
    m.volume = xdotn / 3.0;  // divergence theorem: V = (1/3) integral of x.n dA
    m.meanKappa = m.area > 0.0 ? kappaSum / m.area : 0.0;
    return m;
}

}  // namespace curvflow::levelset
