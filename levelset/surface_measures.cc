// SPDX-License-Identifier: Apache-2.0
#include "levelset/surface_measures.h"

#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>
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
    float operator()(int x, int y, int z) const {
        const int k = 9 * ((x >> 3) + 1) + 3 * ((y >> 3) + 1) + ((z >> 3) + 1);
        const float* d = mData[k];
        return d ? d[((x & 7) << 6) | ((y & 7) << 3) | (z & 7)] : mConstant[k];
    }

private:
    static_assert(Leaf::LOG2DIM == 3, "the index arithmetic assumes 8^3 leaves");
    const float* mData[27];
    float mConstant[27];
};

/// Gradient and Hessian of phi by central differences (index units) at leaf-local x, y, z.
void centralDerivatives(const LeafNeighbourhood& v, int x, int y, int z, double g[3],
                        double h[6]) {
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
    auto body = [&](const tbb::blocked_range<std::size_t>& r) {
        openvdb::tree::ValueAccessor<const openvdb::FloatTree> acc(phi.tree());
        LeafNeighbourhood v;
        for (std::size_t n = r.begin(); n != r.end(); ++n) {
            LeafSums s;
            const auto& leaf = leafs.leaf(n);
            bool moved = false;
            for (auto it = leaf.cbeginValueOn(); it; ++it) {
                ++s.band;
                const double p = *it;
                if (!std::isfinite(p)) { s.finite = false; continue; }
                if (std::abs(p) < dx) ++s.interface;
                if (std::abs(p) >= eps) continue;
                if (!moved) {
                    v.moveTo(acc, leaf.origin());
                    moved = true;
                }
                const openvdb::Coord l = LeafNeighbourhood::Leaf::offsetToLocalCoord(it.pos());
                double d[3], h[6];
                centralDerivatives(v, l[0], l[1], l[2], d, h);
                const double g2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                const double gn = std::sqrt(g2) * invDx;  // |grad phi|, world units
                if (!(g2 > 0.0) || !std::isfinite(gn)) continue;
                // kappa = (|g|^2 tr H - g.H.g) / |g|^3 and K = g.adj(H).g / |g|^4 (DESIGN.md).
                const double hxx = h[0], hyy = h[1], hzz = h[2], hxy = h[3], hxz = h[4],
                             hyz = h[5];
                const double gHg = d[0] * (hxx * d[0] + hxy * d[1] + hxz * d[2]) +
                                   d[1] * (hxy * d[0] + hyy * d[1] + hyz * d[2]) +
                                   d[2] * (hxz * d[0] + hyz * d[1] + hzz * d[2]);
                const double adj[6] = {hyy * hzz - hyz * hyz, hxx * hzz - hxz * hxz,
                                       hxx * hyy - hxy * hxy, hxz * hyz - hxy * hzz,
                                       hxy * hyz - hxz * hyy, hxy * hxz - hxx * hyz};
                const double gAg = adj[0] * d[0] * d[0] + adj[1] * d[1] * d[1] +
                                   adj[2] * d[2] * d[2] +
                                   2.0 * (adj[3] * d[0] * d[1] + adj[4] * d[0] * d[2] +
                                          adj[5] * d[1] * d[2]);
                const double len = std::sqrt(g2);
                const double kappa = (g2 * (hxx + hyy + hzz) - gHg) / (g2 * len) * invDx;
                const double gauss = gAg / (g2 * g2) * invDx * invDx;
                // Smeared delta: (1 + cos(pi phi / eps)) / (2 eps); dA = delta |grad phi| dV.
                const double w = (1.0 + std::cos(kPi * p / eps)) / (2.0 * eps) * dx3;
                const double kT2 = std::max(0.0, kappa * kappa - 2.0 * gauss);
                const openvdb::Vec3d ijk = it.getCoord().asVec3d();
                const openvdb::Vec3d x =
                    linear ? toWorld.transform(ijk) : xform.indexToWorld(ijk);
                if (!std::isfinite(kT2)) { s.finite = false; continue; }
                const openvdb::Vec3d grad(d[0] * invDx, d[1] * invDx, d[2] * invDx);
                s.area += w * gn;
                s.xdotn += w * x.dot(grad);
                s.energy += w * gn * kT2;
                s.kappa += w * gn * kappa;
            }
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
