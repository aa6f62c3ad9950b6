// SPDX-License-Identifier: Apache-2.0
/// Total-curvature flow by the normal-map method (Tasdizen, Whitaker, Burchard & Osher 2002;
/// DESIGN.md "Level-set smoothing", steps 1-4; docs/levelset.md):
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
///      sphere, a kept crease) the force is exactly zero. "aniso" adds an odd-even damping
///      term g (kappa_c - div N0) within 1.5 voxels of the interface (kRippleBand);
///   4. the base class renormalises phi (LevelSetTracker) after every
///      EvolverParams::renormEvery-th iteration, and sooner when the interface has moved
///      towards the band's edge (renormalizationDue()). Only then is the band rebuilt
///      around the interface (dilate, trim); otherwise it is renormalised in place. With
///      normalEvery > 1 a step that processes the normals rebuilds the band before it when
///      the edge is already within a quarter voxel of the trigger (rebuildBeforeAdvance()):
///      a rebuild soon after would otherwise force a second processing.
///
/// The maths of each step as it is computed (index units unless said; every field lives on
/// the band's rows, the inner band is a lane mask on them, band_layout.h; the kernels,
/// normal_diffusion_kernels.cc, do these operations in this order, eight or four voxels at a
/// time):
///
///   normals      in doubles: g_a = (phi(+a) - phi(-a)) * 0.5, or phi(+a) - phi(-a) where
///                one of them is the voxel itself (a neighbour outside the band); |g| =
///                sqrt((g_x^2 + g_y^2) + g_z^2); N0 = float(g * (1 / |g|)), |grad phi| =
///                float(|g| * (1 / dx)); both 0 where |g| is 0 or not finite.
///   differences  D_a f = (f(+a) - f(-a)) * 0.5 in floats, where a neighbour that is not an
///                inner voxel reads as the voxel itself: one-sided where one is missing (no
///                halving), 0 where both are.
///   diffuse      per face (-x, +x, -y, +y, -z, +z) the conductance g_f = 0.5 (g_i + g_j)
///                ("iso": 1), +0 where the neighbour j is not an inner voxel (no flux);
///                w_f = dt g_f, w_c = 1 - dt (((((g_0 + g_1) + g_2) + g_3) + g_4) + g_5),
///                dt = kNormalDt; per component M = ((+0 + w_c N) + w_0 N_0) + ... + w_5 N_5;
///                N' = M * (1 / sqrt((M_x^2 + M_y^2) + M_z^2)), N' = N where that is 0.
///   conductance  v^2 = sum over the axes a and then the components c of (D_a Nr_c)^2;
///                g = exp(-v^2 * (1 / (2 mu^2))) (Cephes' expf, normal_diffusion_kernels.cc).
///   divergence   div N = ((D_x N_x + D_y N_y) + D_z N_z) * (1 / dx).
///   compact      kappa_c = sum over a of (n_a(+1/2) - n_a(-1/2)) * (1 / dx), where n_a(+1/2)
///                = d / sqrt((d^2 + t1^2) + t2^2), d = phi(+a) - phi, t1, t2 the means of the
///                other two components of grad phi (as floats) at the face's two voxels; a
///                face without a voxel across gives the central normal g_a * (1 / |g|), in
///                floats, 0 where |g| is 0.
///   refit        in doubles, force = div N0 - div N, plus g (kappa_c - div N0) where |phi|
///                < 1.5 dx ("aniso"); inc = float((dt |grad phi|) force); phi' = phi + inc in
///                floats. Statistics on the voxels with |phi| < dx and phi' finite: dv =
///                inc / dx; the sum of dv^2 voxel by voxel in inner order within blocks of
///                kBlock inner voxels, the blocks' sums added in block order (the same sums
///                on any number of threads); max |dv|; their count.
///
/// The step is a function of phi alone (which voxels are active, and their values), so a
/// run resumed from a snapshot continues exactly as the uninterrupted run. Which
/// instantiation of the kernels runs (simd::active()) is read once per advance(); both give
/// the same bits. This source, like the kernels', is listed in curvflow_exact_fp()
/// (CMakeLists.txt): the refit's statistics are combined here in doubles, and a fused
/// multiply-add (-ffp-contract) would change their last bits.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "curvature/util/big_buffer.h"
#include "curvature/util/simd.h"
#include "levelset/band_layout.h"
#include "levelset/band_update.h"
#include "levelset/flows.h"
#include "levelset/narrow_band.h"
#include "levelset/normal_diffusion_kernels.h"

namespace curvflow::levelset::detail {

namespace {
/// Inner band (voxels) on which the normals are diffused: |phi| < 3.5. Its edge is a
/// one-sided (zero-flux along the grid axis) boundary, which is wrong for normals that are
/// not axis-aligned, and the error diffuses inward by about 1.6 voxels per iteration (ten
/// sub-steps of dx^2 / 8). With the edge at 3.5 voxels it stays off the interface: a clean
/// sphere keeps its radius and a noisy one keeps improving, where with 2.5 voxels both drift
/// (docs/levelset.md). Costs a band of half-width 4 instead of 3.
constexpr float kInnerBand = 3.5f;
/// The band is rebuilt early when a voxel on its edge (one with an inactive neighbour) is
/// nearer the interface than halfWidth - kEdgeMargin voxels: after a renormalisation edge
/// voxels sit at halfWidth - 1 or further, so the interface has moved half a voxel towards
/// the edge since.
constexpr float kEdgeMargin = 1.5f;
/// A step that processes the normals rebuilds the band first when an edge voxel is nearer the
/// interface than halfWidth - kProcessEdgeMargin voxels (a quarter voxel short of where a
/// rebuild puts the edge), so that the processed target is not thrown away by a rebuild a
/// few iterations later: see rebuildBeforeAdvance().
constexpr float kProcessEdgeMargin = 1.25f;
/// "aniso" adds g (kappa_c - div N0) to the refit force where |phi| < kRippleBand voxels.
/// Farther out the term fights the tracker (the energy jumps at each renormalisation); within
/// 1.5 voxels it is monotone (docs/levelset.md).
///
/// Why the term: N0 and both divergences of the refit are central differences, which are
/// blind to an odd-even (+-A checkerboard) ripple of phi along an axis. Such a ripple then
/// survives any number of iterations and shows as a stripe texture in total curvature.
/// kappa_c, by the compact (staggered) scheme, sees it: kappa_c - div N0 is ~0 on smooth
/// surfaces and large on the ripple; the conductance g keeps a zero force at kept creases.
constexpr double kRippleBand = 1.5;

/// The least float f with double(f) >= x: for a float p, |p| < x exactly when |p| < f.
inline float floatAtLeast(double x) {
    float f = static_cast<float>(x);
    if (double(f) < x) f = std::nextafter(f, std::numeric_limits<float>::infinity());
    return f;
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
    bool renormalizationDue() const override {
        return mNearEdge || (mIteration + 1) % std::max(1, mParams.renormEvery) == 0;
    }
    /// Renormalising in place keeps the band while the interface is away from its edge.
    bool renormalizationKeepsBand() const override { return !mNearEdge; }
    /// In place, the voxels keep their leaf-buffer addresses: the band's rows stay valid.
    void bandRebuilt(bool topologyChanged) override {
        if (topologyChanged) mBand.active.clear();
        mPhiLoaded = false;  // renormalised: the leaf buffers hold new values
    }
    bool renormalizesWhenEnergyRises() const override { return true; }
    /// With normalEvery > 1, a processing step whose band is already near its edge would be
    /// followed by a rebuild, and the rebuild by another processing (the target lives on the
    /// inner band's voxels): rebuild first. Typical at the first step of a noisy input, whose
    /// band edge is not yet at a distance of halfWidth - 1 and soon drifts to the trigger.
    bool rebuildBeforeAdvance() override {
        // Normals processed every iteration are never reused: a rebuild costs no processing.
        if (*mParams.normalEvery <= 1) return false;
        const float limit = (float(mHalfWidth) - kProcessEdgeMargin) * float(mGrid->voxelSize()[0]);
        if (!mBand.matches(*mGrid)) {
            // the first step, or the band was rebuilt: processing is due; take the edge from
            // the value masks, since the rows may have to be built again
            return nearestEdgeDistance(*mGrid, mParams.threaded) < limit;
        }
        if (!processingScheduled()) return false;
        loadBand();
        return bandNearEdge(kProcessEdgeMargin);
    }

    bool advance(double dt, double& rms, double& maxChange) override {
        const FlowKernels& k = flowKernels(simd::active());
        const bool threaded = mParams.threaded;
        const double dx = mGrid->voxelSize()[0];
        const float invDx = float(1.0 / dx);
        // the inner band's rows, in blocks across threads
        auto overRows = [&](const auto& body) { forEachBlock(mInner.rows.size(), threaded, body); };

        // 1. Normals from phi on the inner band. With normalEvery K > 1 the normals are
        //    processed at every K-th iteration (and after a band rebuild, or when this
        //    evolver's iterations were not consecutive); in between phi is refit to the last
        //    target on the inner band selected then (ITK's schedule).
        const bool rebuilt = loadBand();
        const bool process = rebuilt || processingScheduled();
        mLastIteration = mIteration;
        if (process) {
            mInner.select(mBand, mPhi.data(), kInnerBand * float(dx), threaded);
            mTargetIteration = mIteration;
        }
        computeNormals(k, dx);

        // 2. Process the normals (anisotropic: conductance from a regularised copy) and take
        //    div N, the refit's target.
        if (process) {
            const float* g = nullptr;
            if (mAnisotropic) {
                diffuse(k, nullptr, mParams.regularizationIterations, mN0, mN);  // regularised
                const float inv2mu2 =
                    float(1.0 / (2.0 * mParams.conductance * mParams.conductance));
                overRows([&](std::size_t b, std::size_t e) {
                    k.conductance(mBand, mInner, mN, inv2mu2, mG.data(), b, e);
                });
                g = mG.data();
            }
            diffuse(k, g, mParams.normalIterations, mN0, mN);
            overRows([&](std::size_t b, std::size_t e) {
                k.divergence(mBand, mInner, mN, invDx, mDivTarget.data(), b, e);
            });
        }

        // 3. Refit phi: dphi/dt = |grad phi| (div N0 - div N); outer band left to the tracker.
        double sumSq = 0.0;
        maxChange = 0.0;
        bool finite = true;
        const float rippleLimit = floatAtLeast(kRippleBand * dx);
        for (int r = 0; r < mParams.refitIterations && finite; ++r) {
            if (r > 0) computeNormals(k, dx);
            overRows([&](std::size_t b, std::size_t e) {
                k.divergence(mBand, mInner, mN0, invDx, mDivNow.data(), b, e);
            });
            if (mAnisotropic) {
                overRows([&](std::size_t b, std::size_t e) {
                    k.compactCurvature(mBand, mInner, mPhi.data(), mGrad, rippleLimit, invDx,
                                       mKappaC.data(), b, e);
                });
            }
            // The change statistics per block of forEachBlock (fixed blocks of inner voxels),
            // added in block order: the same sums on any thread count.
            mBlockSums.assign((mInner.count + kBlock - 1) / kBlock, ChangeSums{});
            const RefitArgs refit{&mBand, &mInner, mPhi.data(), mDivNow.data(), mDivTarget.data(),
                                  mNormGrad.data(), mAnisotropic ? mG.data() : nullptr,
                                  mAnisotropic ? mKappaC.data() : nullptr, dt, dx,
                                  kRippleBand * dx};
            forEachBlock(mInner.count, threaded, [&](std::size_t b, std::size_t e) {
                k.refit(refit, b, e, mBlockSums[b / kBlock]);
            });
            ChangeSums c;
            for (const ChangeSums& bs : mBlockSums) {
                c.sumSq += bs.sumSq;
                c.maxAbs = std::max(c.maxAbs, bs.maxAbs);
                c.count += bs.count;
                c.finite = c.finite && bs.finite;
            }
            sumSq += c.rms() * c.rms();
            maxChange = std::max(maxChange, c.maxAbs);
            finite = c.finite;
        }
        rms = std::sqrt(sumSq);

        // 4. Has the interface come near the band's edge? (Then rebuild it now.)
        mNearEdge = bandNearEdge(kEdgeMargin);
        return finite;
    }

private:
    /// Build the band's rows if phi's topology changed (@return true then), and load phi onto
    /// them unless it is current (the refit writes both; a renormalisation only the grid).
    bool loadBand() {
        const bool rebuilt = !mBand.matches(*mGrid);
        if (rebuilt) {
            mBand.build(*mGrid, mParams.threaded);
            resizeFields();
        }
        if (rebuilt || !mPhiLoaded) mBand.load(mPhi.data(), mParams.threaded);
        mPhiLoaded = true;
        return rebuilt;
    }
    /// Processing due by the schedule (or because iterations were not consecutive).
    bool processingScheduled() const {
        return mTargetIteration < 0 || mIteration != mLastIteration + 1 ||
               mIteration % std::max(1, *mParams.normalEvery) == 0;
    }
    /// Whether an edge voxel of the loaded band is nearer the interface than halfWidth -
    /// margin voxels.
    bool bandNearEdge(float margin) const {
        const float edgeLimit = (float(mHalfWidth) - margin) * float(mGrid->voxelSize()[0]);
        for (std::size_t k = 0; k < mBand.edgeRows.size(); ++k) {
            const float* row = mPhi.data() + 8 * std::size_t(mBand.edgeRows[k]);
            for (unsigned bits = mBand.edge[k]; bits; bits &= bits - 1) {
                if (std::abs(row[__builtin_ctz(bits)]) < edgeLimit) return true;
            }
        }
        return false;
    }
    /// The fields for the rows just built (each is written before it is read).
    void resizeFields() {
        const std::size_t n = 8 * mBand.rows();
        mN0.resize(n);
        mN.resize(n);
        mNext.resize(n);
        mNormGrad.resize(n);
        mPhi.resize(n);
        mDivNow.resize(n);
        mDivTarget.resize(n);
        mWeights.resize(4 * n);
        if (mAnisotropic) {
            mGrad.resize(n);
            mG.resize(n);
            mKappaC.resize(n);
        }
    }
    /// Step 1 on every row of the band: N0, |grad phi| and ("aniso") grad phi.
    void computeNormals(const FlowKernels& k, double dx) {
        const NormalsOut out{&mN0, mNormGrad.data(), mAnisotropic ? &mGrad : nullptr};
        forEachBlock(mBand.rows(), mParams.threaded, [&](std::size_t b, std::size_t e) {
            k.normals(mBand, mPhi.data(), 1.0 / dx, out, b, e);
        });
    }
    /// `iterations` explicit sub-steps of dN/dt = div(g grad N) (g null: 1) from `from`, the
    /// result in `to` (mNext is the scratch of the sub-steps after the first).
    void diffuse(const FlowKernels& k, const float* g, int iterations, const NormalField& from,
                 NormalField& to) {
        if (iterations <= 0) {
            to = from;
            return;
        }
        const bool threaded = mParams.threaded;
        forEachBlock(mBand.rows(), threaded, [&](std::size_t b, std::size_t e) {
            k.weights(mBand, mInner, g, mWeights.data(), b, e);
        });
        for (int i = 0; i < iterations; ++i) {
            const NormalField& in = i == 0 ? from : to;
            NormalField& out = i == 0 ? to : mNext;
            forEachBlock(mInner.rows.size(), threaded, [&](std::size_t b, std::size_t e) {
                k.diffuse(mBand, mInner, mWeights.data(), in, out, b, e);
            });
            if (i > 0) std::swap(to, mNext);
        }
    }

    bool mAnisotropic;
    bool mNearEdge = false;
    bool mPhiLoaded = false;    ///< mPhi equals the grid's values (see advance)
    int mTargetIteration = -1;  ///< iteration whose normals mDivTarget and mG hold; -1: none
    int mLastIteration = -2;    ///< the iteration of the last advance()
    BandRows mBand;
    InnerBand mInner;  ///< selected at each processing step
    // Fields on mBand's rows: the normals, the processed and the scratch copy, and ("aniso")
    // grad phi; |grad phi|, phi, div N0, div N, g, kappa_c; the diffusion weights.
    NormalField mN0, mN, mNext, mGrad;
    BigVector<float> mNormGrad, mPhi, mDivNow, mDivTarget, mG, mKappaC, mWeights;
    std::vector<ChangeSums> mBlockSums;  ///< the refit's change statistics per block
};
}  // namespace

std::unique_ptr<Evolver> makeNormalDiffusionFlow(openvdb::FloatGrid::Ptr phi,
                                                 const EvolverParams& params, bool anisotropic) {
    return std::make_unique<NormalDiffusionFlow>(std::move(phi), params, anisotropic);
}

}  // namespace curvflow::levelset::detail
