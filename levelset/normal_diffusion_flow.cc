// SPDX-License-Identifier: Apache-2.0
/// Total-curvature flow by the normal-map method (Tasdizen, Whitaker, Burchard & Osher 2002;
/// DESIGN.md "Level-set smoothing", steps 1-4):
///   1. N0 = grad phi / |grad phi| on the inner band (interface voxels and neighbours);
///   2. diffuse N on the surface, dN/dt = div(g grad N), keeping |N| = 1. Because phi is a
///      signed distance, N is constant along the normal, so the 3D Laplacian of N equals its
///      surface Laplacian at the interface: a 7-point scheme on the band is the surface
///      diffusion (Neumann at the inner band's edge, consistent with that). Isotropic: g = 1.
///      Anisotropic: g = exp(-(|grad Nr| dx)^2 / (2 mu^2)) on a regularised copy Nr of N0
///      (a few isotropic sub-steps first, Catte et al.), so the conductance sees creases
///      rather than the noise;
///   3. refit phi: dphi/dt = |grad phi| (kappa - div N), with kappa = div N0 by the same
///      central differences as div N: wherever the processing left the normals alone (a clean
///      sphere, a kept crease) the force is exactly zero;
///   4. the base class renormalises phi and rebuilds the band (LevelSetTracker).
/// The inner band is flattened once per iteration into arrays with a 6-neighbour table, so
/// the diffusion sub-steps are plain array sweeps (cost ~ interface voxels x sub-steps).
#include <openvdb/tree/LeafManager.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "levelset/band_update.h"
#include "levelset/flows.h"
#include "levelset/narrow_band.h"

namespace curvflow::levelset::detail {

namespace {
using openvdb::Coord;
using openvdb::Vec3f;

/// Explicit normal-diffusion sub-step in index units: dt = 1/8 voxel^2 < 1/6 (stability).
constexpr float kNormalDt = 0.125f;
/// Inner band (voxels) on which the normals are diffused: |phi| < 3.5. Its edge is a
/// one-sided (zero-flux along the grid axis) boundary, which is wrong for normals that are
/// not axis-aligned; the error diffuses inward by about 1.6 voxels per iteration (10 sub-steps
/// of dx^2/8). With the edge at 2.5 voxels it reached the interface: a clean sphere of radius
/// 16 voxels shrank by 0.009 voxel and roughened to 0.009 voxel RMS in 200 iterations, and a
/// noisy one stalled at 6.6x less error; at 3.5 voxels drift and roughness are 0.0008 and
/// 0.0024 voxel and the noisy sphere keeps improving (10x at 400 iterations). Costs a band of
/// half-width 4 instead of 3.
constexpr float kInnerBand = 3.5f;

/// The inner band as arrays: voxel i at ijk[i], neighbours nb[i][2a] (-a) and nb[i][2a+1]
/// (+a), -1 where the neighbour is outside the inner band. Indices follow leaf order.
struct InnerBand {
    std::vector<Coord> ijk;
    std::vector<std::array<std::int32_t, 6>> nb;

    void build(const openvdb::FloatGrid& phi, bool threaded) {
        const float limit = kInnerBand * float(phi.voxelSize()[0]);
        openvdb::Int32Tree index(phi.tree(), -1, openvdb::TopologyCopy());
        openvdb::tree::LeafManager<openvdb::Int32Tree> leafs(index);
        std::vector<std::size_t> offset(leafs.leafCount() + 1, 0);
        forEachLeaf(leafs.leafCount(), threaded, [&](std::size_t n) {
            const auto* src = phi.tree().probeConstLeaf(leafs.leaf(n).origin());
            std::size_t c = 0;
            for (auto it = leafs.leaf(n).beginValueOn(); it; ++it) {
                if (src && std::abs(src->getValue(it.pos())) < limit) ++c;
            }
            offset[n + 1] = c;
        });
        for (std::size_t n = 0; n < leafs.leafCount(); ++n) offset[n + 1] += offset[n];
        ijk.resize(offset.back());
        nb.resize(offset.back());
        forEachLeaf(leafs.leafCount(), threaded, [&](std::size_t n) {
            const auto* src = phi.tree().probeConstLeaf(leafs.leaf(n).origin());
            std::size_t i = offset[n];
            for (auto it = leafs.leaf(n).beginValueOn(); it; ++it) {
                if (src && std::abs(src->getValue(it.pos())) < limit) {
                    ijk[i] = it.getCoord();
                    it.setValue(std::int32_t(i++));
                } else {
                    it.setValueOff();
                }
            }
        });
        forEachBlock(threaded, [&](std::size_t b, std::size_t e) {
            openvdb::tree::ValueAccessor<const openvdb::Int32Tree> acc(index);
            for (std::size_t i = b; i < e; ++i) {
                for (int a = 0; a < 3; ++a) {
                    for (int s = 0; s < 2; ++s) {
                        Coord q = ijk[i];
                        q[a] += s ? 1 : -1;
                        std::int32_t j;
                        nb[i][2 * a + s] = acc.probeValue(q, j) ? j : -1;
                    }
                }
            }
        });
    }

    std::size_t size() const { return ijk.size(); }

    /// Run body(begin, end) over blocks of voxel indices.
    template <class BodyT>
    void forEachBlock(bool threaded, const BodyT& body) const {
        const std::size_t n = ijk.size(), block = 2048;
        forEachLeaf((n + block - 1) / block, threaded, [&](std::size_t k) {
            body(k * block, std::min(n, (k + 1) * block));
        });
    }

    /// Central difference of field `f` at voxel i along axis a (index units), one-sided at
    /// the inner band's edge, 0 when both neighbours are missing.
    template <class T>
    T diff(const std::vector<T>& f, std::size_t i, int a) const {
        const std::int32_t m = nb[i][2 * a], p = nb[i][2 * a + 1];
        if (m >= 0 && p >= 0) return (f[p] - f[m]) * 0.5f;
        if (p >= 0) return f[p] - f[i];
        if (m >= 0) return f[i] - f[m];
        return T(0);
    }
};

/// Central-difference gradient of phi (index units) at ijk, one-sided next to the band's edge.
template <class AccT>
openvdb::Vec3d phiGradient(const AccT& acc, const Coord& ijk) {
    openvdb::Vec3d g;
    const double c = acc.getValue(ijk);
    for (int a = 0; a < 3; ++a) {
        Coord qp = ijk, qm = ijk;
        qp[a] += 1;
        qm[a] -= 1;
        float vp, vm;
        const bool hp = acc.probeValue(qp, vp), hm = acc.probeValue(qm, vm);
        g[a] = hp && hm ? 0.5 * (double(vp) - vm) : hp ? vp - c : hm ? c - vm : 0.0;
    }
    return g;
}

/// N0 = grad phi / |grad phi|, and |grad phi| (world units), on the inner band.
void computeNormals(const openvdb::FloatGrid& phi, const InnerBand& band, bool threaded,
                    std::vector<Vec3f>& normals, std::vector<float>& normGrad) {
    normals.resize(band.size());
    normGrad.resize(band.size());
    const double invDx = 1.0 / phi.voxelSize()[0];
    band.forEachBlock(threaded, [&](std::size_t b, std::size_t e) {
        openvdb::tree::ValueAccessor<const openvdb::FloatTree> acc(phi.tree());
        for (std::size_t i = b; i < e; ++i) {
            const openvdb::Vec3d g = phiGradient(acc, band.ijk[i]);
            const double len = g.length();
            const bool ok = len > 0.0 && std::isfinite(len);
            normals[i] = ok ? Vec3f(g / len) : Vec3f(0.f);
            normGrad[i] = ok ? float(len * invDx) : 0.f;
        }
    });
}

/// `iterations` explicit sub-steps of dN/dt = div(g grad N), renormalising N to unit length.
/// g empty: conductance 1. Face conductance: mean of the two voxels' g.
void diffuseNormals(const InnerBand& band, const std::vector<float>& g, int iterations,
                    bool threaded, std::vector<Vec3f>& normals) {
    std::vector<Vec3f> next(normals.size());
    const bool iso = g.empty();
    for (int iter = 0; iter < iterations; ++iter) {
        band.forEachBlock(threaded, [&](std::size_t b, std::size_t e) {
            for (std::size_t i = b; i < e; ++i) {
                const Vec3f nc = normals[i];
                Vec3f flux(0.f);
                for (int f = 0; f < 6; ++f) {
                    const std::int32_t j = band.nb[i][f];
                    if (j < 0) continue;
                    const float gf = iso ? 1.f : 0.5f * (g[i] + g[j]);
                    flux += gf * (normals[j] - nc);
                }
                const Vec3f nn = nc + kNormalDt * flux;
                const float len = nn.length();
                next[i] = len > 0.f ? nn / len : nc;
            }
        });
        normals.swap(next);
    }
}

/// Perona-Malik conductance on the normals' variation per voxel, v^2 = sum_a |dN/da|^2
/// (index units, so v is about the angle the normal turns per voxel): g = exp(-v^2/(2 mu^2)).
std::vector<float> conductance(const InnerBand& band, const std::vector<Vec3f>& normals,
                               double mu, bool threaded) {
    std::vector<float> g(band.size());
    const float inv2mu2 = float(1.0 / (2.0 * mu * mu));
    band.forEachBlock(threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i) {
            float v2 = 0.f;
            for (int a = 0; a < 3; ++a) v2 += band.diff(normals, i, a).lengthSqr();
            g[i] = std::exp(-v2 * inv2mu2);
        }
    });
    return g;
}

/// div N (1/world units) by central differences.
void divergence(const InnerBand& band, const std::vector<Vec3f>& normals, double dx,
                bool threaded, std::vector<float>& div) {
    div.resize(band.size());
    const float invDx = float(1.0 / dx);
    band.forEachBlock(threaded, [&](std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i) {
            float d = 0.f;
            for (int a = 0; a < 3; ++a) d += band.diff(normals, i, a)[a];
            div[i] = d * invDx;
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
    /// Normals on the inner band (|phi| < 3.5 voxels, gradients one-sided at its edge).
    int requiredHalfWidthVoxels() const override { return levelset::requiredHalfWidthVoxels(3); }

protected:
    bool advance(double dt, double& rms, double& maxChange) override {
        openvdb::FloatGrid& phi = *mGrid;
        const bool threaded = mParams.threaded;
        const double dx = phi.voxelSize()[0];

        // 1. Normals from phi on the inner band.
        InnerBand band;
        band.build(phi, threaded);
        std::vector<Vec3f> n0, normals;
        std::vector<float> normGrad, divTarget, divNow, g;
        computeNormals(phi, band, threaded, n0, normGrad);
        normals = n0;

        // 2. Process the normals (anisotropic: conductance from a regularised copy).
        if (mAnisotropic) {
            std::vector<Vec3f> regularised = n0;
            diffuseNormals(band, {}, mParams.regularizationIterations, threaded, regularised);
            g = conductance(band, regularised, mParams.conductance, threaded);
        }
        diffuseNormals(band, g, mParams.normalIterations, threaded, normals);

        // 3. Refit phi: dphi/dt = |grad phi| (div N0 - div N); outer band left to the tracker.
        divergence(band, normals, dx, threaded, divTarget);
        std::vector<float> increment(band.size());
        double sumSq = 0.0;
        maxChange = 0.0;
        bool finite = true;
        for (int r = 0; r < mParams.refitIterations && finite; ++r) {
            if (r > 0) computeNormals(phi, band, threaded, n0, normGrad);
            divergence(band, n0, dx, threaded, divNow);
            band.forEachBlock(threaded, [&](std::size_t b, std::size_t e) {
                for (std::size_t i = b; i < e; ++i) {
                    increment[i] = float(dt * double(normGrad[i]) *
                                         (double(divNow[i]) - double(divTarget[i])));
                }
            });
            // Apply (serially: cheap, and the sums are then in a fixed order).
            openvdb::tree::ValueAccessor<openvdb::FloatTree> acc(phi.tree());
            ChangeSums c;
            for (std::size_t i = 0; i < band.size(); ++i) {
                const float p = acc.getValue(band.ijk[i]);
                const float q = p + increment[i];
                acc.setValueOnly(band.ijk[i], q);
                if (!std::isfinite(q)) { c.finite = false; continue; }
                if (std::abs(p) < dx) {
                    const double dv = increment[i] / dx;
                    c.sumSq += dv * dv;
                    c.maxAbs = std::max(c.maxAbs, std::abs(dv));
                    ++c.count;
                }
            }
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
