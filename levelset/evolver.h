// SPDX-License-Identifier: Apache-2.0
/// @file levelset/evolver.h
/// @brief Curvature flows of narrow-band level sets behind one interface, and the driver
/// loop that runs them with stop rules and a per-iteration snapshot hook.
///
/// The surface is the zero level set of phi, an `openvdb::FloatGrid` of class GRID_LEVEL_SET
/// holding a signed distance (world units, NEGATIVE INSIDE, the OpenVDB convention) on a
/// narrow band. Curvature sign: convex is positive, kappa = k1 + k2 = div(grad phi/|grad phi|)
/// (a sphere of radius r has kappa = 2/r). OpenVDB's "mean curvature" is (k1+k2)/2; every
/// number here is kappa = k1 + k2 unless it says "mean".
///
/// Methods (DESIGN.md "Level-set smoothing"; Tasdizen, Whitaker, Burchard & Osher 2002):
/// - "mcf"    mean-curvature flow, dphi/dt = |grad phi| kappa (second order; baseline).
///            A sphere follows r(t)^2 = r0^2 - 4t (speed k1+k2, 3D).
/// - "iso"    total-curvature flow by the normal-map method: normals N0 = grad phi/|grad phi|,
///            diffuse N on the surface with conductance 1, then refit phi to them,
///            dphi/dt = |grad phi| (div(grad phi/|grad phi|) - div N); keep phi a distance.
/// - "aniso"  the same with an edge-stopping (Perona-Malik) conductance on the normals'
///            variation, g = exp(-(|grad N| dx)^2 / (2 mu^2)), measured on a regularised
///            normal field, so strong creases survive while noise goes. Within 1.5 voxels of
///            the interface its refit force also gets g (kappa_c - div N0), kappa_c the
///            compact (staggered) curvature of phi: it damps the odd-even ripple of phi that
///            central differences cannot see (docs/levelset.md).
/// - "fourth" direct explicit fourth-order flow dphi/dt = -|grad phi| Laplacian(kappa);
///            stable only for dt below ~dx^4 / 48: a baseline meant to fail past its bound.
///
/// Time is in world units squared (the time of kappa-flow; dt = dx^2/6 at dtFactor 1 for
/// "mcf" is the same motion per iteration as one OpenVDB LevelSetFilter::meanCurvature()).
///
/// Failure is a result: run() returns RunStatus::Diverged / Collapsed with a reason and
/// never throws once the evolver is built.
#pragma once

#include <openvdb/openvdb.h>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "curvature/util/progress.h"
#include "levelset/narrow_band.h"

namespace curvflow::levelset {

/// @brief Parameters of every evolver (fields a method does not use are ignored, and recorded).
struct EvolverParams {
    /// Time step as a fraction of the scheme's stability bound: dt = dtFactor * stableDt().
    double dtFactor = 0.9;
    /// Anisotropic edge-stopping conductance mu, dimensionless: the normals' variation per
    /// voxel (|grad N| dx, about the angle in radians the normal turns across one voxel) at
    /// which diffusion is damped by exp(-1/2). Noise after regularisation sits well below,
    /// a 90-degree crease well above. "aniso" only; must be > 0.
    double conductance = 0.1;
    /// Explicit normal-diffusion sub-steps per iteration ("iso", "aniso"), each dt = dx^2/8.
    int normalIterations = 10;
    /// Isotropic sub-steps applied to a copy of the normals before the conductance is
    /// measured (Catte-style regularisation of Perona-Malik; "aniso" only).
    int regularizationIterations = 4;
    /// Refit sub-steps of phi towards the processed normals per iteration ("iso", "aniso").
    int refitIterations = 1;
    /// "iso", "aniso": process the normals (diffusion, conductance, the target div N) at
    /// every K-th iteration, counted from iteration 0, and after every band rebuild; the
    /// iterations in between only refit phi to the last target, on the inner band selected
    /// then. That is the schedule of ITK's fourth-order filters (ProcessNormals once per
    /// MaxRefitIteration iterations, or when the interface leaves the normals' band). 1: every
    /// iteration. Unset: the method's default, defaultNormalEvery(method) (makeEvolver sets
    /// it). A run resumed at a multiple of K repeats the uninterrupted run.
    std::optional<int> normalEvery;
    /// Narrow-band half-width in voxels; 0: derived from the widest stencil in use
    /// (requiredHalfWidthVoxels()). A value below the requirement is a ConfigError.
    int halfWidthVoxels = 0;
    /// Eikonal renormalisation iterations of OpenVDB's LevelSetTracker per renormalisation.
    int renormIterations = 1;
    /// Upwind scheme of those iterations (every method, every renormalisation it makes).
    /// Unset: the method's default, defaultRenormScheme(method); makeEvolver sets it, so
    /// Evolver::params() always says which scheme runs.
    std::optional<RenormScheme> renormScheme;
    /// "iso", "aniso": renormalise (and rebuild the band) after every K-th iteration, counted
    /// from iteration 0, and also after any iteration that brought the interface within
    /// halfWidth - 1.5 voxels of the band's edge or raised the total-curvature energy (so the
    /// energy stays as monotone as with K = 1). "mcf" and "fourth" renormalise after every
    /// iteration. Must be >= 1. 1: every iteration (the method as published).
    int renormEvery = 4;
    /// false: every loop runs serially (results are identical either way).
    bool threaded = true;
    // Which instruction set the vector kernels use is not a parameter: every kernel follows
    // simd::active() (curvature/util/simd.h), read once per step (per advance() of "iso" and
    // "aniso", per call of the renormalisation and the surface measures); results are
    // identical either way.
};

/// @brief What one iteration did and what the surface is now. Iteration 0 describes the
/// input. Lengths in world units unless the name says voxels.
struct StepStats {
    int iteration = 0;           ///< 0 = the input, then 1, 2, ...
    double time = 0.0;           ///< simulated time after this iteration (world units^2)
    double dt = 0.0;             ///< time step taken (0 for iteration 0)
    double rmsChangeVoxels = 0;  ///< RMS change of phi on interface voxels, in voxels
    double maxChangeVoxels = 0;  ///< max |change of phi| on interface voxels, in voxels
    double area = 0.0;           ///< surface area (world units^2)
    double volume = 0.0;         ///< enclosed volume (world units^3)
    double energy = 0.0;         ///< total-curvature energy, integral of kT^2 = k1^2 + k2^2 dA
    double meanKappa = 0.0;      ///< area-weighted mean of kappa = k1 + k2 (1/world units)
    std::size_t bandVoxels = 0;  ///< active voxels of the narrow band
    std::size_t interfaceVoxels = 0;  ///< band voxels with |phi| < dx (cost follows these)
    double seconds = 0.0;        ///< wall time of this iteration (stepping + renormalisation)
    double renormSeconds = 0.0;  ///< of which LevelSetTracker renormalisation
    bool finite = true;          ///< false: phi held NaN/Inf after the step
};

/// @brief A curvature flow of one level set, which it owns and modifies in place.
/// Build with makeEvolver(). Not thread-safe itself; its loops use TBB inside.
class Evolver {
public:
    virtual ~Evolver() = default;

    /// @brief The method name: "mcf", "iso", "aniso" or "fourth".
    virtual std::string name() const = 0;

    /// @brief The scheme's stability bound on dt, from dx (world units^2):
    /// "mcf" dx^2/6, "iso"/"aniso" dx^2/6 (refit), "fourth" dx^4/72.
    virtual double stableDt() const = 0;

    /// @brief dtFactor * stableDt(): the step run() takes.
    double dt() const { return mParams.dtFactor * stableDt(); }

    /// @brief Advance phi by one iteration of time step `dt` (world units^2), renormalise
    /// it to a signed distance when due (every step for "mcf" and "fourth", rebuilding the
    /// band around the interface; EvolverParams::renormEvery for "iso" and "aniso", which
    /// rebuild the band only when the interface nears its edge and otherwise renormalise in
    /// place), then measure.
    /// @return the statistics of the new state. Never throws on numerical trouble: NaN/Inf
    /// show as `finite == false` (phi is then left as it is).
    StepStats step(double dt);

    /// @brief Statistics of the current state without stepping (used for iteration 0).
    StepStats measure() const;

    /// @brief The level set now (const: observers never modify it).
    const openvdb::FloatGrid& grid() const { return *mGrid; }
    /// @brief The grid itself. Between steps it must not be changed except through the
    /// evolver: "iso" and "aniso" keep addresses into its leaf buffers between
    /// renormalisations (values are re-read every step; a changed topology or reallocated
    /// leaf buffers are not allowed).
    openvdb::FloatGrid::Ptr gridPtr() const { return mGrid; }

    const EvolverParams& params() const { return mParams; }
    int iteration() const { return mIteration; }
    double time() const { return mTime; }
    /// @brief Continue a run from a saved snapshot: the grid is the state after `iteration`
    /// iterations at simulated time `time` (phi is the whole state of every method).
    void resumeAt(int iteration, double time) {
        mIteration = iteration;
        mTime = time;
        mHaveEnergy = false;
    }

    /// @brief Band half-width the widest stencil of this method needs (voxels).
    virtual int requiredHalfWidthVoxels() const = 0;
    /// @brief Band half-width in use (voxels).
    int halfWidthVoxels() const { return mHalfWidth; }

protected:
    Evolver(openvdb::FloatGrid::Ptr phi, const EvolverParams& params);
    /// @brief Set up the band (called by makeEvolver once the method is known).
    /// @throw ConfigError when params.halfWidthVoxels is below the requirement.
    void prepareBand();
    /// @brief One update of phi by `dt`, written into the grid (band topology unchanged),
    /// with the RMS and max change on interface voxels (voxels). Returns false on NaN/Inf.
    virtual bool advance(double dt, double& rmsChangeVoxels, double& maxChangeVoxels) = 0;
    /// @brief Whether step() renormalises after the advance() it just made (called with
    /// mIteration not yet incremented). Must depend on phi and the iteration count only, so
    /// that a run resumed from a snapshot repeats the uninterrupted one. Default: always.
    virtual bool renormalizationDue() const { return true; }
    /// @brief Whether the renormalisation step() is about to make may keep the band's
    /// topology (renormalizeInPlace: no dilation, no trim) because the interface is well
    /// inside the band. Must depend on phi only (see renormalizationDue()). Default: false,
    /// the band is rebuilt around the interface every time (renormalize()).
    virtual bool renormalizationKeepsBand() const { return false; }
    /// @brief Called after each renormalisation. `topologyChanged`: the band was rebuilt
    /// (voxels added and removed); otherwise only the values changed (renormalizeInPlace keeps
    /// every voxel's leaf-buffer address).
    virtual void bandRebuilt(bool /*topologyChanged*/) {}
    /// @brief Whether step() should rebuild the band (renormalise around the interface, as
    /// when renormalizationKeepsBand() is false) before this iteration's advance(): for a
    /// method whose advance() does expensive work tied to the band's voxels (iso/aniso's
    /// normal processing), which a rebuild right after it would throw away. Like
    /// renormalizationDue() a function of phi and the iteration count only. Default: false.
    virtual bool rebuildBeforeAdvance() { return false; }
    /// @brief true: a step that was not due to renormalise still does when it raised the
    /// total-curvature energy (then measures again). Default: false.
    virtual bool renormalizesWhenEnergyRises() const { return false; }

    openvdb::FloatGrid::Ptr mGrid;
    EvolverParams mParams;
    int mHalfWidth = 3;
    int mIteration = 0;
    double mTime = 0.0;
    /// Energy of phi now (renormalizesWhenEnergyRises): set by every step and by measure(),
    /// so that the first step does not measure the input again after run() has.
    mutable double mEnergy = 0.0;
    mutable bool mHaveEnergy = false;  ///< false: measure phi before the next step
    RenormScratch mRenormScratch;  ///< kept between in-place renormalisations

    friend std::unique_ptr<Evolver> makeEvolver(const std::string&, openvdb::FloatGrid::Ptr,
                                                const EvolverParams&);
};

/// @brief The method names makeEvolver() accepts, in a stable order.
const std::vector<std::string>& methodNames();

/// @brief The renormalisation scheme `method` uses unless EvolverParams::renormScheme says
/// otherwise: second-order ENO for "iso", HJWENO5 for the others. For "iso" the cheaper,
/// more dissipative scheme also gives the lower error on noisy and clean inputs; "aniso"
/// keeps creases better with HJWENO5, so it keeps HJWENO5 (the comparison: docs/benchmarks.md,
/// rows `*/renorm-scheme=*`).
RenormScheme defaultRenormScheme(const std::string& method);

/// @brief How often `method` processes its normals unless EvolverParams::normalEvery says
/// otherwise: every 4th iteration for "iso", every iteration for the others. "iso" then runs
/// much faster per iteration for about the same error; "aniso" loses some of its error and
/// crease accuracy, so it processes every iteration (docs/benchmarks.md, rows
/// `*/normal-every=*`). ITK's fourth-order filters process theirs at most once per 100.
int defaultNormalEvery(const std::string& method);

/// @brief Build the evolver `method` ("mcf", "iso", "aniso", "fourth") on `phi`, which it
/// then owns and modifies in place (pass a deep copy to keep the input). The band is widened
/// to the method's requirement when narrower (LevelSetTracker::resize) and renormalised.
/// @throw ConfigError for an unknown method, a grid that is not a float level set, a
/// non-positive voxel size, dtFactor <= 0, conductance <= 0 for "aniso", or a band
/// half-width below the requirement.
std::unique_ptr<Evolver> makeEvolver(const std::string& method, openvdb::FloatGrid::Ptr phi,
                                     const EvolverParams& params = {});

/// @brief When a run ends. A limit of 0 is "no limit"; at least one of maxIterations and
/// maxTime must be set.
struct StopRules {
    int maxIterations = 50;            ///< stop after this many iterations
    double maxTime = 0.0;              ///< stop at this simulated time; the last dt is clipped
    double rmsToleranceVoxels = 0.0;   ///< stop when rmsChangeVoxels falls below this
    /// diverged when energy exceeds (1 + tol) * (the smallest energy seen so far)
    double energyGrowthTolerance = 1.0;
    /// collapsed when |volume - volume0| / volume0 exceeds this
    double volumeLossTolerance = 0.5;
};

/// @brief How a run ended.
enum class RunStatus { Ok, Diverged, Collapsed };

/// @brief "ok", "diverged", "collapsed".
const char* runStatusName(RunStatus status);

struct RunResult {
    RunStatus status = RunStatus::Ok;
    std::string reason;      ///< why it stopped: "reached 50 iterations", "NaN/Inf in phi", ...
    StepStats initial;       ///< iteration 0
    StepStats last;          ///< the last iteration taken (== initial when none)
    int iterations = 0;
    double seconds = 0.0;    ///< wall time of all steps (hook time excluded)
};

/// @brief What a resumed run compares its failure checks with: the original run's iteration-0
/// statistics (volume change is measured from them) and the least energy seen up to the
/// snapshot (energy growth is measured from it), so that a run interrupted and resumed stops
/// where the uninterrupted run would.
struct RunReference {
    StepStats initial;
    double minEnergy = 0.0;
};

/// @brief Called with iteration 0 (the input) and after every iteration, including the one
/// that diverged. Return false to stop the run (status ok, reason "stopped by snapshot hook").
/// The grid must not be kept beyond the call (it changes with the next step; copy it).
using SnapshotHook = std::function<bool(const openvdb::FloatGrid&, const StepStats&)>;

/// @brief Run `evolver` with time step evolver.dt() until a stop rule or a failure.
/// Failure checks after each step: NaN/Inf -> diverged; energy growth past tolerance ->
/// diverged; volume change past tolerance or no interface left -> collapsed.
/// With `resume` (a run continued from a snapshot, Evolver::resumeAt), the hook is not called
/// for the current state (the original run saw it), the failure checks use `resume`'s
/// references, and `rules.maxIterations` counts the iterations of this call.
/// @throw ConfigError when no iteration or time limit is set; exceptions from `hook`
/// propagate.
RunResult run(Evolver& evolver, const StopRules& rules, const SnapshotHook& hook = {},
              Progress* progress = nullptr, const RunReference* resume = nullptr);

}  // namespace curvflow::levelset
