// SPDX-License-Identifier: Apache-2.0
/// Total-curvature flow by the normal-map method (Tasdizen, Whitaker, Burchard & Osher 2002;
/// DESIGN.md "Level-set smoothing", steps 1-4):
///   1. N0 = grad phi / |grad phi| on the band;
///   2. diffuse N on the surface, dN/dt = div(g grad N), keeping |N| = 1. Because phi is a
///      signed distance, N is constant along the normal, so the 3D Laplacian of N equals its
///      surface Laplacian at the interface: a 7-point scheme on the band is the surface
///      diffusion. Isotropic: g = 1. Anisotropic: g = exp(-(|grad Nr| dx)^2 / (2 mu^2)) on a
///      regularised copy Nr of N0 (a few isotropic sub-steps first, Catte et al.), so the
///      conductance sees creases rather than the noise;
///   3. refit phi: dphi/dt = |grad phi| (kappa - div N), kappa from OpenVDB's CurvatureStencil;
///   4. the base class renormalises phi and rebuilds the band (LevelSetTracker).
/// A clean sphere is a fixed point: its normal field's Laplacian is parallel to N, so the
/// renormalised diffused normals equal N0 and the refit force vanishes up to O(dx^2).
#include <openvdb/math/Stencils.h>

#include <cmath>

#include "levelset/band_update.h"
#include "levelset/flows.h"
#include "levelset/narrow_band.h"

namespace curvflow::levelset::detail {

namespace {
using openvdb::Coord;
using openvdb::Vec3f;
using openvdb::Vec3fTree;
using openvdb::FloatTree;

/// Explicit normal-diffusion sub-step in index units: dt = 1/8 voxel^2 < 1/6 (stability).
constexpr float kNormalDt = 0.125f;

/// Central difference of a band field along axis `a` (index units), one-sided next to the
/// band's edge and 0 when both neighbours are missing.
template <class AccT, class T>
T bandDiff(const AccT& acc, const Coord& ijk, int a, const T& centre) {
    Coord qp = ijk, qm = ijk;
    qp[a] += 1;
    qm[a] -= 1;
    T vp, vm;
    const bool hp = acc.probeValue(qp, vp), hm = acc.probeValue(qm, vm);
    if (hp && hm) return (vp - vm) * 0.5f;
    if (hp) return vp - centre;
    if (hm) return centre - vm;
    return T(0);
}

/// Band within which the normals are processed (voxels): interface voxels (|phi| < 1) and
/// their neighbours, with a margin.
constexpr double kInnerBand = 2.5;

/// Deactivate the voxels of `normals` beyond the inner band.
void restrictToInnerBand(const openvdb::FloatGrid& phi, Vec3fTree& normals, bool threaded) {
    const float limit = float(kInnerBand * phi.voxelSize()[0]);
    openvdb::tree::LeafManager<Vec3fTree> leafs(normals);
    forEachLeaf(leafs.leafCount(), threaded, [&](std::size_t n) {
        auto& leaf = leafs.leaf(n);
        const auto* src = phi.tree().probeConstLeaf(leaf.origin());
        if (!src) return;
        for (auto it = leaf.beginValueOn(); it; ++it) {
            if (!(std::abs(src->getValue(it.pos())) < limit)) it.setValueOff();
        }
    });
}

/// N0 = grad phi / |grad phi| at every band voxel.
void computeNormals(const openvdb::FloatGrid& phi, Vec3fTree& normals, bool threaded) {
    openvdb::tree::LeafManager<Vec3fTree> leafs(normals);
    forEachLeaf(leafs.leafCount(), threaded, [&](std::size_t n) {
        openvdb::tree::ValueAccessor<const FloatTree> acc(phi.tree());
        for (auto it = leafs.leaf(n).beginValueOn(); it; ++it) {
            const Coord ijk = it.getCoord();
            const float c = acc.getValue(ijk);
            Vec3f g(bandDiff(acc, ijk, 0, c), bandDiff(acc, ijk, 1, c), bandDiff(acc, ijk, 2, c));
            const float len = g.length();
            it.setValue(len > 0.f && std::isfinite(len) ? g / len : Vec3f(0.f));
        }
    });
}

/// `iterations` explicit sub-steps of dN/dt = div(g grad N), renormalising N to unit length.
/// g == nullptr: conductance 1. Face conductance: mean of the two voxels' g. Neumann at the
/// band's edge (a missing neighbour contributes no flux).
void diffuseNormals(Vec3fTree& normals, const FloatTree* g, int iterations, bool threaded) {
    openvdb::tree::LeafManager<Vec3fTree> leafs(normals, 1);
    for (int iter = 0; iter < iterations; ++iter) {
        forEachLeaf(leafs.leafCount(), threaded, [&](std::size_t n) {
            openvdb::tree::ValueAccessor<const Vec3fTree> acc(normals);
            std::unique_ptr<openvdb::tree::ValueAccessor<const FloatTree>> gacc;
            if (g) gacc = std::make_unique<openvdb::tree::ValueAccessor<const FloatTree>>(*g);
            auto& out = leafs.getBuffer(n, 1);
            for (auto it = leafs.leaf(n).cbeginValueOn(); it; ++it) {
                const Coord ijk = it.getCoord();
                const Vec3f nc = *it;
                const float gc = gacc ? gacc->getValue(ijk) : 1.f;
                Vec3f flux(0.f);
                for (int a = 0; a < 3; ++a) {
                    for (int s = -1; s <= 1; s += 2) {
                        Coord q = ijk;
                        q[a] += s;
                        Vec3f nq;
                        if (!acc.probeValue(q, nq)) continue;
                        const float gf = gacc ? 0.5f * (gc + gacc->getValue(q)) : 1.f;
                        flux += gf * (nq - nc);
                    }
                }
                const Vec3f nn = nc + kNormalDt * flux;
                const float len = nn.length();
                out.setValue(it.pos(), len > 0.f ? nn / len : nc);
            }
        });
        leafs.swapLeafBuffer(1);
    }
}

/// Perona-Malik conductance on the normals' variation per voxel, v^2 = sum_a |dN/da|^2
/// (index units, so v is about the angle the normal turns per voxel): g = exp(-v^2/(2 mu^2)).
void conductance(const Vec3fTree& normals, double mu, FloatTree& g, bool threaded) {
    openvdb::tree::LeafManager<FloatTree> leafs(g);
    const float inv2mu2 = static_cast<float>(1.0 / (2.0 * mu * mu));
    forEachLeaf(leafs.leafCount(), threaded, [&](std::size_t n) {
        openvdb::tree::ValueAccessor<const Vec3fTree> acc(normals);
        for (auto it = leafs.leaf(n).beginValueOn(); it; ++it) {
            const Coord ijk = it.getCoord();
            const Vec3f c = acc.getValue(ijk);
            float v2 = 0.f;
            for (int a = 0; a < 3; ++a) v2 += bandDiff(acc, ijk, a, c).lengthSqr();
            it.setValue(std::exp(-v2 * inv2mu2));
        }
    });
}

/// div N (1/world units) by central differences (one-sided at the band's edge).
void divergence(const Vec3fTree& normals, double dx, FloatTree& div, bool threaded) {
    openvdb::tree::LeafManager<FloatTree> leafs(div);
    const float invDx = static_cast<float>(1.0 / dx);
    forEachLeaf(leafs.leafCount(), threaded, [&](std::size_t n) {
        openvdb::tree::ValueAccessor<const Vec3fTree> acc(normals);
        for (auto it = leafs.leaf(n).beginValueOn(); it; ++it) {
            const Coord ijk = it.getCoord();
            const Vec3f c = acc.getValue(ijk);
            float d = 0.f;
            for (int a = 0; a < 3; ++a) d += bandDiff(acc, ijk, a, c)[a];
            it.setValue(d * invDx);
        }
    });
}

class NormalDiffusionFlow final : public Evolver {
public:
    NormalDiffusionFlow(openvdb::FloatGrid::Ptr phi, const EvolverParams& p, bool anisotropic)
        : Evolver(std::move(phi), p), mAnisotropic(anisotropic) {}
    std::string name() const override { return mAnisotropic ? "aniso" : "iso"; }
    /// The refit is second order like mean-curvature flow: dt <= dx^2 / 6.
    double stableDt() const override {
        const double dx = mGrid->voxelSize()[0];
        return dx * dx / 6.0;
    }
    /// Normals (radius 1), then their divergence (radius 1); diffusion is Neumann at the edge.
    int requiredHalfWidthVoxels() const override { return levelset::requiredHalfWidthVoxels(2); }

protected:
    bool advance(double dt, double& rms, double& maxChange) override {
        const openvdb::FloatGrid& phi = *mGrid;
        const bool threaded = mParams.threaded;
        const double dx = phi.voxelSize()[0];

        // 1. Normals from phi, on the inner band |phi| < kInnerBand dx: the refit needs them
        // only at interface voxels and their neighbours; beyond, Neumann (N is constant
        // along the normal of a signed distance).
        Vec3fTree normals(phi.tree(), Vec3f(0.f), openvdb::TopologyCopy());
        restrictToInnerBand(phi, normals, threaded);
        computeNormals(phi, normals, threaded);
        Vec3fTree normals0(normals);

        // 2. Process the normals (anisotropic: conductance from a regularised copy).
        std::unique_ptr<FloatTree> g;
        if (mAnisotropic) {
            Vec3fTree regularised(normals);
            diffuseNormals(regularised, nullptr, mParams.regularizationIterations, threaded);
            g = std::make_unique<FloatTree>(normals, 1.f, openvdb::TopologyCopy());
            conductance(regularised, mParams.conductance, *g, threaded);
        }
        diffuseNormals(normals, g.get(), mParams.normalIterations, threaded);

        // 3. Refit phi to the processed normals: dphi/dt = |grad phi| (kappa - div N), with
        // kappa = div N0 by the same central differences as div N, so that wherever the
        // processing left the normals alone (a clean sphere, a kept crease) the force is
        // exactly zero rather than the difference of two discretisations.
        FloatTree divTarget(normals, 0.f, openvdb::TopologyCopy());
        divergence(normals, dx, divTarget, threaded);
        FloatTree divNow(normals, 0.f, openvdb::TopologyCopy());
        struct State {
            openvdb::tree::ValueAccessor<const FloatTree> target, now;
            openvdb::tree::ValueAccessor<const FloatTree> phi;
        };
        double sumSq = 0.0;
        maxChange = 0.0;
        bool finite = true;
        const double invDx = 1.0 / dx;
        for (int r = 0; r < mParams.refitIterations && finite; ++r) {
            if (r > 0) computeNormals(phi, normals0, threaded);
            divergence(normals0, dx, divNow, threaded);
            const ChangeSums c = updateBand(
                *mGrid, threaded,
                [&] { return State{{divTarget}, {divNow}, {phi.tree()}}; },
                [dt, invDx](State& st, const Coord& ijk, float v) {
                    float now, target;
                    if (!st.now.probeValue(ijk, now)) return 0.0;  // outer band: tracker's job
                    target = st.target.getValue(ijk);
                    double g2 = 0.0;
                    for (int a = 0; a < 3; ++a) {
                        const double d = bandDiff(st.phi, ijk, a, v) * invDx;
                        g2 += d * d;
                    }
                    return dt * std::sqrt(g2) * (double(now) - double(target));
                });
            sumSq += c.rms() * c.rms();
            maxChange = std::max(maxChange, c.maxAbs);
            finite = c.finite;
        }
        rms = std::sqrt(sumSq);
        return finite;
    }

private:
    bool mAnisotropic;
};
}  // namespace

std::unique_ptr<Evolver> makeNormalDiffusionFlow(openvdb::FloatGrid::Ptr phi,
                                                 const EvolverParams& params, bool anisotropic) {
    return std::make_unique<NormalDiffusionFlow>(std::move(phi), params, anisotropic);
}

}  // namespace curvflow::levelset::detail
