// SPDX-License-Identifier: Apache-2.0
/// Area, volume and energy of a level set (surface_measures.h). The per-voxel terms are one
/// kernel written over lanes (curvature/util/lanes.h: four doubles, a half row of a leaf)
/// and instantiated plainly and for AVX2, picked by simd::active() per measureSurface() call.
/// This source is listed in curvflow_exact_fp() (CMakeLists.txt): compiled with
/// -ffp-contract=off, both instantiations perform the same operations in the same order and
/// give the same bits.
#include "levelset/surface_measures.h"

#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include "curvature/util/lanes.h"
#include "curvature/util/math.h"

namespace curvflow::levelset {

namespace {
/// phi on one leaf and a layer of voxels around it, in a 10^3 block: the leaf's buffer and
/// what the 19-point stencil of its voxels reads from its 6 face and 12 edge neighbours (a
/// neighbour that is a tile gives its value, as the tree would). The 8 corner regions are
/// never read. One fill per leaf, then every voxel's stencil is 19 branch-free reads.
class PaddedLeaf {
public:
    using Leaf = openvdb::FloatTree::LeafNodeType;
    static constexpr int kDim = int(Leaf::DIM);
    static constexpr int kSide = kDim + 2;

    template <class AccT>
    void fill(AccT& acc, const Leaf& leaf) {
        const float* src = leaf.buffer().data();
        for (int x = 0; x < kDim; ++x) {
            for (int y = 0; y < kDim; ++y) {
                std::memcpy(mData + index(x, y, 0), src + ((x << 6) | (y << 3)),
                            sizeof(float) * kDim);
            }
        }
        const openvdb::Coord origin = leaf.origin();
        // the 6 face and 12 edge neighbours, each with its offsets known at compile time (so
        // that no index arithmetic over the 27 offsets runs per leaf)
        copyNeighbour<-1, 0, 0>(acc, origin);
        copyNeighbour<1, 0, 0>(acc, origin);
        copyNeighbour<0, -1, 0>(acc, origin);
        copyNeighbour<0, 1, 0>(acc, origin);
        copyNeighbour<0, 0, -1>(acc, origin);
        copyNeighbour<0, 0, 1>(acc, origin);
        copyNeighbour<-1, -1, 0>(acc, origin);
        copyNeighbour<-1, 1, 0>(acc, origin);
        copyNeighbour<1, -1, 0>(acc, origin);
        copyNeighbour<1, 1, 0>(acc, origin);
        copyNeighbour<-1, 0, -1>(acc, origin);
        copyNeighbour<-1, 0, 1>(acc, origin);
        copyNeighbour<1, 0, -1>(acc, origin);
        copyNeighbour<1, 0, 1>(acc, origin);
        copyNeighbour<0, -1, -1>(acc, origin);
        copyNeighbour<0, -1, 1>(acc, origin);
        copyNeighbour<0, 1, -1>(acc, origin);
        copyNeighbour<0, 1, 1>(acc, origin);
    }
    /// Where the value at leaf-local x, y, z lives; x, y and z step by kStrideX, kStrideY, 1.
    const float* at(int x, int y, int z) const { return mData + index(x, y, z); }
    static constexpr int kStrideX = kSide * kSide, kStrideY = kSide;

private:
    /// The padded cells of the neighbour leaf at offset (OX, OY, OZ) (each -1, 0 or 1, at most
    /// two nonzero): its face or edge layer next to this leaf, or its tile value where it is
    /// no leaf.
    template <int OX, int OY, int OZ, class AccT>
    void copyNeighbour(AccT& acc, const openvdb::Coord& origin) {
        const openvdb::Coord c = origin.offsetBy(kDim * OX, kDim * OY, kDim * OZ);
        const Leaf* other = acc.probeConstLeaf(c);
        // padded coordinates [lo, hi) per axis; the neighbour's own are these & 7
        constexpr int xlo = OX < 0 ? -1 : OX > 0 ? kDim : 0, xhi = OX == 0 ? kDim : xlo + 1;
        constexpr int ylo = OY < 0 ? -1 : OY > 0 ? kDim : 0, yhi = OY == 0 ? kDim : ylo + 1;
        constexpr int zlo = OZ < 0 ? -1 : OZ > 0 ? kDim : 0;
        if (other) {
            const float* data = other->buffer().data();
            for (int x = xlo; x < xhi; ++x) {
                for (int y = ylo; y < yhi; ++y) {
                    const float* run = data + (((x & 7) << 6) | ((y & 7) << 3));
                    if constexpr (OZ == 0) {  // a whole run along z, contiguous on both sides
                        std::memcpy(mData + index(x, y, 0), run, sizeof(float) * kDim);
                    } else {
                        mData[index(x, y, zlo)] = run[zlo & 7];
                    }
                }
            }
            return;
        }
        const float tile = acc.getValue(c);
        for (int x = xlo; x < xhi; ++x) {
            for (int y = ylo; y < yhi; ++y) {
                if constexpr (OZ == 0) {
                    std::fill(mData + index(x, y, 0), mData + index(x, y, 0) + kDim, tile);
                } else {
                    mData[index(x, y, zlo)] = tile;
                }
            }
        }
    }

    static_assert(Leaf::LOG2DIM == 3, "the index arithmetic assumes 8^3 leaves");
    static constexpr int index(int x, int y, int z) {
        return (x + 1) * kSide * kSide + (y + 1) * kSide + (z + 1);
    }
    // the reads of a half row's stencil stay within [1, 999] (the 4-wide loads included)
    float mData[kSide * kSide * kSide] = {};
};

using simd::D4;
using simd::F8;
using simd::I8;
using simd::L4;

/// The curvature terms of four voxels: |g|^2 and |g| (index units), kappa (world units) and
/// kappa^2 - 2 K (before the clamp at 0), and the smeared delta's weight w. Every lane
/// computes the formulas in the order written: kappa = (|g|^2 tr H - g.H.g) / |g|^3,
/// K = g.adj(H).g / |g|^4 (DESIGN.md).
struct Terms4 {
    D4 g2, len, kappa, t, w;
};

/// 1 / (2n)!, n = 11 .. 1, alternating in sign: cos(v) = 1 + sum_n kCos[11 - n] v^(2n) + ...
constexpr double kCos[11] = {-1.0 / 1124000727777607680000.0, 1.0 / 2432902008176640000.0,
                             -1.0 / 6402373705728000.0,      1.0 / 20922789888000.0,
                             -1.0 / 87178291200.0,           1.0 / 479001600.0,
                             -1.0 / 3628800.0,               1.0 / 40320.0,
                             -1.0 / 720.0,                   1.0 / 24.0,
                             -0.5};

/// cos(v) for |v| <= pi/2 by its Taylor series to v^22 (the first term left out is below
/// 1.2e-17): the smeared delta's weight without a libm call per voxel. The polynomial in
/// u = v^2 by Estrin's scheme, pairs of terms combined with u^2, u^4, u^8, so that its
/// longest chain of dependent operations is 8 instead of Horner's 23.
CURVFLOW_INLINE D4 cosHalfRange(D4 v) {
    const D4 u = v * v, u2 = u * u, u4 = u2 * u2, u8 = u4 * u4;
    const D4 p0 = 1.0 + kCos[10] * u, p1 = kCos[9] + kCos[8] * u, p2 = kCos[7] + kCos[6] * u,
             p3 = kCos[5] + kCos[4] * u, p4 = kCos[3] + kCos[2] * u, p5 = kCos[1] + kCos[0] * u;
    const D4 q0 = p0 + p1 * u2, q1 = p2 + p3 * u2, q2 = p4 + p5 * u2;
    return (q0 + q1 * u4) + q2 * u8;
}

/// The curvature terms of the four voxels (x, y, z0 .. z0 + 3) whose value is at `c` in a
/// PaddedLeaf: gradient and Hessian by central differences (index units), then the terms.
/// The weight w of each voxel is the smeared delta (1 + cos(pi p / eps)) / (2 eps) dx^3 =
/// cos^2(pi p / (2 eps)) dx^3 / eps, p its value (|p| < eps for the lanes that are used).
CURVFLOW_INLINE void curvatureTerms(const float* c, D4 (&d)[3], double halfPiOverEps,
                                    double dx3OverEps, double invDx, Terms4& out) {
    constexpr int X = PaddedLeaf::kStrideX, Y = PaddedLeaf::kStrideY;
    auto at = [c](int offset) { return simd::loadF4AsD4(c + offset); };  // exact
    const D4 p = at(0);
    const D4 xm = at(-X), xp = at(X), ym = at(-Y), yp = at(Y), zm = at(-1), zp = at(1);
    d[0] = 0.5 * (xp - xm);
    d[1] = 0.5 * (yp - ym);
    d[2] = 0.5 * (zp - zm);
    // 0.25 (((a - b) - c) + d) over the four diagonal neighbours along strides s and t
    auto cross = [&](int s, int t) {
        return 0.25 * (((at(s + t) - at(s - t)) - at(t - s)) + at(-s - t));
    };
    const D4 hxx = (xp - 2.0 * p) + xm, hyy = (yp - 2.0 * p) + ym, hzz = (zp - 2.0 * p) + zm;
    const D4 hxy = cross(X, Y), hxz = cross(X, 1), hyz = cross(Y, 1);
    const D4 g2 = (d[0] * d[0] + d[1] * d[1]) + d[2] * d[2];
    const D4 gHg = (d[0] * ((hxx * d[0] + hxy * d[1]) + hxz * d[2]) +
                    d[1] * ((hxy * d[0] + hyy * d[1]) + hyz * d[2])) +
                   d[2] * ((hxz * d[0] + hyz * d[1]) + hzz * d[2]);
    const D4 adj[6] = {hyy * hzz - hyz * hyz, hxx * hzz - hxz * hxz, hxx * hyy - hxy * hxy,
                       hxz * hyz - hxy * hzz, hxy * hyz - hxz * hyy, hxy * hxz - hxx * hyz};
    const D4 gAg = ((adj[0] * d[0] * d[0] + adj[1] * d[1] * d[1]) + adj[2] * d[2] * d[2]) +
                   2.0 * ((adj[3] * d[0] * d[1] + adj[4] * d[0] * d[2]) + adj[5] * d[1] * d[2]);
    const D4 len = simd::sqrt(g2);
    const D4 kappa = (g2 * ((hxx + hyy) + hzz) - gHg) / (g2 * len) * invDx;
    const D4 gauss = gAg / (g2 * g2) * invDx * invDx;
    out.g2 = g2;
    out.len = len;
    out.kappa = kappa;
    out.t = kappa * kappa - 2.0 * gauss;
    const D4 half = cosHalfRange(p * halfPiOverEps);
    out.w = half * half * dx3OverEps;
}

/// What the kernel needs besides phi: the smeared delta, the scale, the index-to-world map.
struct Frame {
    double halfPiOverEps, dx3OverEps, invDx;
    float dxBound, epsBound;              ///< the least floats >= dx and >= eps
    bool linear;                          ///< toWorld is the map; else xform->indexToWorld
    openvdb::Mat4d toWorld;
    const openvdb::math::Transform* xform;
};

/// Per-lane partial sums of one leaf: added up lane by lane at the leaf's end. `bad`: set
/// in the lanes that met a voxel with an infinite kT^2.
struct Sums4 {
    D4 area = {0, 0, 0, 0}, xdotn = {0, 0, 0, 0}, energy = {0, 0, 0, 0}, kappa = {0, 0, 0, 0};
    L4 bad = {0, 0, 0, 0};
};

/// The terms of the four voxels (ijk.x, ijk.y, ijk.z .. ijk.z + 3), whose value is at `c` in a
/// PaddedLeaf, added to `sums` in the lanes set in `lanes` that have |grad phi| > 0 and
/// finite (a lane with an infinite kT^2 is marked in sums.bad instead). No branch per voxel:
/// the lanes left out add an exact +0.
template <class Isa>
CURVFLOW_INLINE void addTerms(const float* c, unsigned lanes, const openvdb::Coord& ijk,
                              const Frame& f, Sums4& sums) {
    D4 d[3];
    Terms4 t;
    curvatureTerms(c, d, f.halfPiOverEps, f.dx3OverEps, f.invDx, t);
    const D4 zero = {0, 0, 0, 0};
    const D4 gn = t.len * f.invDx;  // |grad phi|, world units
    // x - x is 0 exactly when x is finite
    const L4 use =
        simd::laneMask4(lanes) & simd::gt<Isa>(t.g2, zero) & simd::eq<Isa>(gn - gn, zero);
    // std::max(0.0, t): NaN gives 0
    const D4 kT2 = simd::blend<Isa>(simd::gt<Isa>(t.t, zero), t.t, zero);
    const L4 finite = simd::eq<Isa>(kT2 - kT2, zero);
    sums.bad = sums.bad | (use & ~finite);
    const L4 keep = use & finite;
    D4 xw[3];
    if (f.linear) {  // the row-vector convention of Mat4d::transform
        const D4 z = {double(ijk.z()), double(ijk.z() + 1), double(ijk.z() + 2),
                      double(ijk.z() + 3)};
        const double x = ijk.x(), y = ijk.y();
        for (int a = 0; a < 3; ++a) {
            xw[a] = ((x * f.toWorld(0, a) + y * f.toWorld(1, a)) + z * f.toWorld(2, a)) +
                    f.toWorld(3, a);
        }
    } else {
        for (int l = 0; l < 4; ++l) {
            const openvdb::Vec3d w = f.xform->indexToWorld(ijk.offsetBy(0, 0, l).asVec3d());
            for (int a = 0; a < 3; ++a) xw[a][l] = w[a];
        }
    }
    const D4 xdotn =
        (xw[0] * (d[0] * f.invDx) + xw[1] * (d[1] * f.invDx)) + xw[2] * (d[2] * f.invDx);
    const D4 wgn = t.w * gn;  // dA = delta |grad phi| dV
    sums.area = sums.area + simd::keep(keep, wgn);
    sums.xdotn = sums.xdotn + simd::keep(keep, t.w * xdotn);
    sums.energy = sums.energy + simd::keep(keep, wgn * kT2);
    sums.kappa = sums.kappa + simd::keep(keep, wgn * t.kappa);
}

struct LeafSums {
    double area = 0, xdotn = 0, energy = 0, kappa = 0;
    std::size_t band = 0, interface = 0;
    bool finite = true;
};

using Accessor = openvdb::tree::ValueAccessor<const openvdb::FloatTree>;

/// One leaf's sums, row by row (x, y): count the active voxels, mark those within the smeared
/// delta's support, and take each half row that has one (z 0-3, 4-7) four voxels at a time,
/// into per-lane sums added up in lane order at the end.
template <class Isa>
CURVFLOW_INLINE void measureLeafKernel(Accessor& acc, const openvdb::FloatTree::LeafNodeType& leaf,
                                       const Frame& frame, PaddedLeaf& v, LeafSums& s) {
    Sums4 lanes;
    const float* data = leaf.buffer().data();
    bool filled = false;
    const auto& mask = leaf.getValueMask();
    const F8 maxFloat = simd::splatF8(std::numeric_limits<float>::max());
    const F8 dxBound = simd::splatF8(frame.dxBound), epsBound = simd::splatF8(frame.epsBound);
    for (int row = 0; row < 64; ++row) {
        // the mask's words as bytes: byte (8 x + y) holds the z-bits of row (x, y)
        const unsigned active =
            unsigned(mask.template getWord<std::uint64_t>(row >> 3) >> (8 * (row & 7))) & 0xffu;
        if (active == 0) continue;
        // per z: |p| finite, |p| < dx, |p| < eps (false for NaN: ordered comparisons), as the
        // bits z, 8 + z and 16 + z of one word (one reduction across the lanes, not three)
        const F8 p = simd::abs(simd::loadF8(data + 8 * row));
        const I8 bit = {1, 2, 4, 8, 16, 32, 64, 128};
        const I8 packed = (simd::le<Isa>(p, maxFloat) & bit) |
                          (simd::lt<Isa>(p, dxBound) & (bit << 8)) |
                          (simd::lt<Isa>(p, epsBound) & (bit << 16));
        simd::I4 half = simd::low4(packed) | simd::high4(packed);
        half = half | __builtin_shufflevector(half, half, 2, 3, 0, 1);
        half = half | __builtin_shufflevector(half, half, 1, 0, 3, 2);
        const unsigned word = unsigned(half[0]);
        const unsigned finite = word & 0xffu, inside = (word >> 8) & 0xffu;
        const unsigned near = (word >> 16) & active;
        s.band += std::size_t(popcount64(active));
        s.interface += std::size_t(popcount64(inside & active));
        if ((finite & active) != active) s.finite = false;
        if (near == 0) continue;
        if (!filled) {
            v.fill(acc, leaf);
            filled = true;
        }
        const int x = row >> 3, y = row & 7;
        for (int z0 = 0; z0 < 8; z0 += 4) {
            const unsigned bits = (near >> z0) & 0xfu;
            if (bits == 0) continue;
            addTerms<Isa>(v.at(x, y, z0), bits, leaf.origin().offsetBy(x, y, z0), frame, lanes);
        }
    }
    for (int l = 0; l < 4; ++l) {  // lane order: thread-count independent
        s.area += lanes.area[l];
        s.xdotn += lanes.xdotn[l];
        s.energy += lanes.energy[l];
        s.kappa += lanes.kappa[l];
    }
    s.finite = s.finite && (lanes.bad[0] | lanes.bad[1] | lanes.bad[2] | lanes.bad[3]) == 0;
}

using LeafFn = void (*)(Accessor&, const openvdb::FloatTree::LeafNodeType&, const Frame&,
                        PaddedLeaf&, LeafSums&);
void measureLeafPlain(Accessor& acc, const openvdb::FloatTree::LeafNodeType& leaf,
                      const Frame& frame, PaddedLeaf& v, LeafSums& s) {
    measureLeafKernel<simd::Plain>(acc, leaf, frame, v, s);
}
#if CURVFLOW_X86
CURVFLOW_TARGET_AVX2 void measureLeafAvx2(Accessor& acc,
                                          const openvdb::FloatTree::LeafNodeType& leaf,
                                          const Frame& frame, PaddedLeaf& v, LeafSums& s) {
    measureLeafKernel<simd::Avx2>(acc, leaf, frame, v, s);
}
#endif
}  // namespace

SurfaceMeasures measureSurface(const openvdb::FloatGrid& phi, bool threaded) {
    using LeafManager = openvdb::tree::LeafManager<const openvdb::FloatTree>;
    LeafManager leafs(phi.tree());
    std::vector<LeafSums> sums(leafs.leafCount());
    const double dx = phi.voxelSize()[0], dx3 = dx * dx * dx;
    const double eps = 1.5 * dx;  // smeared-delta half-width
    const double kPi = 3.14159265358979323846;
    const openvdb::math::Transform& xform = phi.transform();
    // For a float p, p < x (in double) exactly when p < the least float >= x.
    auto floatBound = [](double x) {
        float f = static_cast<float>(x);
        if (double(f) < x) f = std::nextafter(f, std::numeric_limits<float>::infinity());
        return f;
    };

    // Index-to-world without a virtual call per voxel when the map is affine (it always is
    // for the level sets built here; a frustum map falls back to the transform).
    Frame frame;
    frame.halfPiOverEps = 0.5 * kPi / eps;
    frame.dx3OverEps = dx3 / eps;
    frame.invDx = 1.0 / dx;
    frame.dxBound = floatBound(dx);
    frame.epsBound = floatBound(eps);
    frame.linear = xform.isLinear();
    frame.toWorld =
        frame.linear ? xform.baseMap()->getAffineMap()->getConstMat4() : openvdb::Mat4d::identity();
    frame.xform = &xform;
    LeafFn measureLeaf = measureLeafPlain;
#if CURVFLOW_X86
    if (simd::avx2()) measureLeaf = measureLeafAvx2;
#endif
    auto body = [&](const tbb::blocked_range<std::size_t>& r) {
        Accessor acc(phi.tree());
        PaddedLeaf v;
        for (std::size_t n = r.begin(); n != r.end(); ++n) {
            LeafSums s;
            measureLeaf(acc, leafs.leaf(n), frame, v, s);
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
