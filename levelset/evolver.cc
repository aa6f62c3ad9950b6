// SPDX-License-Identifier: Apache-2.0
#include "levelset/evolver.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "curvature/util/error.h"
#include "curvature/util/timer.h"
#include "levelset/flows.h"
#include "levelset/narrow_band.h"
#include "levelset/surface_measures.h"

namespace curvflow::levelset {

Evolver::Evolver(openvdb::FloatGrid::Ptr phi, const EvolverParams& params)
    : mGrid(std::move(phi)), mParams(params) {}

void Evolver::prepareBand() {
    const int required = requiredHalfWidthVoxels();
    const int want = mParams.halfWidthVoxels > 0 ? mParams.halfWidthVoxels : required;
    CF_CHECK(ConfigError, want >= required, "band half-width ", want, " voxels < ", required,
             " required by method '", name(), "' (widest stencil: tracker HJWENO5 radius ",
             kTrackerStencilRadius, ", method reach + 1) [hint: --band-width 0 derives it]");
    mHalfWidth = want;
    // A grid holding NaN/Inf is left alone: run() reports it as diverged at iteration 0.
    if (!allFinite(*mGrid)) return;
    if (bandHalfWidthVoxels(*mGrid) != mHalfWidth) {
        resizeBand(*mGrid, mHalfWidth, mParams.threaded);
    }
}

StepStats Evolver::measure() const {
    const SurfaceMeasures m = measureSurface(*mGrid, mParams.threaded);
    StepStats s;
    s.iteration = mIteration;
    s.time = mTime;
    s.area = m.area;
    s.volume = m.volume;
    s.energy = m.energy;
    s.meanKappa = m.meanKappa;
    s.bandVoxels = m.bandVoxels;
    s.interfaceVoxels = m.interfaceVoxels;
    s.finite = m.finite;
    mEnergy = s.energy;  // phi is changed only by step() (gridPtr()'s contract)
    mHaveEnergy = true;
    return s;
}

StepStats Evolver::step(double dt) {
    WallTimer timer;
    const bool watchEnergy = renormalizesWhenEnergyRises();
    if (watchEnergy && !mHaveEnergy) measure();  // resumed, or not measured yet: sets mEnergy
    const double energyBefore = mEnergy;  // (measure() below overwrites mEnergy)
    double rms = 0.0, maxChange = 0.0;
    double renormSeconds = 0.0;
    auto renorm = [&](bool mayKeepBand) {
        WallTimer renormTimer;
        const bool keep = mayKeepBand && renormalizationKeepsBand();
        if (keep) {
            renormalizeInPlace(*mGrid, mParams.renormIterations, mParams.threaded,
                               *mParams.renormScheme, &mRenormScratch);
        } else {
            renormalize(*mGrid, mParams.renormIterations, mParams.threaded, *mParams.renormScheme,
                        &mRenormScratch);
        }
        bandRebuilt(!keep);
        renormSeconds += renormTimer.seconds();
    };
    bool finite = std::isfinite(dt) && dt > 0.0;
    if (finite && rebuildBeforeAdvance()) renorm(false);
    finite = finite && advance(dt, rms, maxChange);
    const bool due = finite && renormalizationDue();
    if (due) renorm(true);
    ++mIteration;
    mTime += dt;
    StepStats s = measure();
    if (finite && s.finite && !due && watchEnergy && s.energy > energyBefore) {
        renorm(true);
        s = measure();
    }
    mEnergy = s.energy;
    s.dt = dt;
    s.rmsChangeVoxels = rms;
    s.maxChangeVoxels = maxChange;
    s.finite = finite && s.finite;
    s.renormSeconds = renormSeconds;
    s.seconds = timer.seconds();
    return s;
}

const std::vector<std::string>& methodNames() {
    static const std::vector<std::string> names = {"mcf", "iso", "aniso", "fourth"};
    return names;
}

RenormScheme defaultRenormScheme(const std::string& method) {
    return method == "iso" ? RenormScheme::Second : RenormScheme::Hjweno5;
}

int defaultNormalEvery(const std::string& method) { return method == "iso" ? 4 : 1; }

std::unique_ptr<Evolver> makeEvolver(const std::string& method, openvdb::FloatGrid::Ptr phi,
                                     const EvolverParams& given) {
    EvolverParams params = given;
    if (!params.renormScheme) params.renormScheme = defaultRenormScheme(method);
    if (!params.normalEvery) params.normalEvery = defaultNormalEvery(method);
    CF_CHECK(ConfigError, phi != nullptr, "makeEvolver: null grid");
    CF_CHECK(ConfigError, phi->getGridClass() == openvdb::GRID_LEVEL_SET, "grid '",
             phi->getName(), "' is not a level set [hint: volumeToLevelSet(grid, iso, inside)]");
    CF_CHECK(ConfigError, phi->hasUniformVoxels() && phi->voxelSize()[0] > 0.0,
             "level set needs uniform voxels of positive size");
    CF_CHECK(ConfigError, params.dtFactor > 0.0 && std::isfinite(params.dtFactor),
             "dt factor must be > 0, got ", params.dtFactor);
    CF_CHECK(ConfigError, params.normalIterations >= 0 && params.refitIterations >= 1 &&
                              params.regularizationIterations >= 0 &&
                              params.renormIterations >= 1 && params.renormEvery >= 1 &&
                              *params.normalEvery >= 1,
             "iteration counts: normal >= 0, regularization >= 0, refit >= 1, renorm >= 1, "
             "renorm-every >= 1, normal-every >= 1");
    CF_CHECK(ConfigError, params.halfWidthVoxels >= 0, "band half-width must be >= 0 (0: derive)");
    std::unique_ptr<Evolver> e;
    if (method == "mcf") {
        e = detail::makeMeanCurvatureFlow(std::move(phi), params);
    } else if (method == "iso") {
        e = detail::makeNormalDiffusionFlow(std::move(phi), params, false);
    } else if (method == "aniso") {
        CF_CHECK(ConfigError, params.conductance > 0.0 && std::isfinite(params.conductance),
                 "anisotropic conductance mu must be > 0, got ", params.conductance,
                 " [hint: 0.1 keeps 90-degree creases; larger is closer to 'iso']");
        e = detail::makeNormalDiffusionFlow(std::move(phi), params, true);
    } else if (method == "fourth") {
        e = detail::makeFourthOrderFlow(std::move(phi), params);
    } else {
        throw ConfigError("unknown smoothing method '" + method +
                          "' [hint: one of mcf, iso, aniso, fourth]");
    }
    e->prepareBand();
    return e;
}

const char* runStatusName(RunStatus status) {
    switch (status) {
        case RunStatus::Ok: return "ok";
        case RunStatus::Diverged: return "diverged";
        case RunStatus::Collapsed: return "collapsed";
    }
    return "unknown";
}

namespace {
std::string fmt(double v) {
    std::ostringstream os;
    os.precision(4);
    os << v;
    return os.str();
}

/// @brief The failure a state shows, if any (empty: none).
bool checkFailure(const StepStats& s, const StepStats& s0, double minEnergy,
                  const StopRules& rules, RunResult& result) {
    if (!s.finite) {
        result.status = RunStatus::Diverged;
        result.reason = "NaN/Inf in phi at iteration " + std::to_string(s.iteration);
        return true;
    }
    if (s.interfaceVoxels == 0 || s.area <= 0.0) {
        result.status = RunStatus::Collapsed;
        result.reason = "no interface left (band vanished) at iteration " +
                        std::to_string(s.iteration);
        return true;
    }
    if (rules.energyGrowthTolerance > 0.0 && s.iteration > 0 &&
        s.energy > (1.0 + rules.energyGrowthTolerance) * minEnergy) {
        result.status = RunStatus::Diverged;
        result.reason = "energy grew to " + fmt(s.energy) + " > (1 + " +
                        fmt(rules.energyGrowthTolerance) + ") x minimum " + fmt(minEnergy) +
                        " at iteration " + std::to_string(s.iteration);
        return true;
    }
    if (rules.volumeLossTolerance > 0.0 && s0.volume > 0.0) {
        const double change = std::abs(s.volume - s0.volume) / s0.volume;
        if (change > rules.volumeLossTolerance) {
            result.status = RunStatus::Collapsed;
            result.reason = "volume changed by " + fmt(100.0 * change) + "% > " +
                            fmt(100.0 * rules.volumeLossTolerance) + "% at iteration " +
                            std::to_string(s.iteration);
            return true;
        }
    }
    return false;
}
}  // namespace

RunResult run(Evolver& evolver, const StopRules& rules, const SnapshotHook& hook,
              Progress* progress, const RunReference* resume) {
    CF_CHECK(ConfigError, rules.maxIterations > 0 || rules.maxTime > 0.0,
             "a run needs an iteration limit or a time limit [hint: --iterations N or --time T]");
    CF_CHECK(ConfigError, rules.maxIterations >= 0 && rules.maxTime >= 0.0,
             "stop limits must be >= 0");
    RunResult result;
    result.initial = resume ? resume->initial : evolver.measure();
    result.last = resume ? evolver.measure() : result.initial;
    if (progress) progress->begin("smooth " + evolver.name(), rules.maxIterations);
    struct EndGuard {
        Progress* p;
        ~EndGuard() { if (p) p->end(); }
    } endGuard{progress};

    if (!resume && hook && !hook(evolver.grid(), result.initial)) {
        result.reason = "stopped by snapshot hook";
        return result;
    }
    if (!result.initial.finite) {
        result.status = RunStatus::Diverged;
        result.reason = "NaN/Inf in the input level set";
        return result;
    }
    if (result.initial.interfaceVoxels == 0 || result.initial.area <= 0.0) {
        result.status = RunStatus::Collapsed;
        result.reason = "the input level set has no interface";
        return result;
    }
    const double dt0 = evolver.dt();
    double minEnergy = resume ? resume->minEnergy : result.initial.energy;
    for (;;) {
        if (rules.maxIterations > 0 && result.iterations >= rules.maxIterations) {
            result.reason = "reached " + std::to_string(rules.maxIterations) + " iterations";
            break;
        }
        double dt = dt0;
        if (rules.maxTime > 0.0) {
            const double left = rules.maxTime - evolver.time();
            if (left <= 1e-12 * rules.maxTime) {
                result.reason = "reached time " + fmt(rules.maxTime);
                break;
            }
            dt = std::min(dt, left);
        }
        if (progress && progress->cancelled()) {
            result.reason = "cancelled";
            break;
        }
        const StepStats s = evolver.step(dt);
        result.seconds += s.seconds;
        result.last = s;
        ++result.iterations;
        const bool failed = checkFailure(s, result.initial, minEnergy, rules, result);
        if (s.finite) minEnergy = std::min(minEnergy, s.energy);
        if (progress) {
            progress->advance();
            progress->status("E " + fmt(s.energy) + " rms " + fmt(s.rmsChangeVoxels));
        }
        const bool goOn = !hook || hook(evolver.grid(), s);
        if (failed) break;
        if (!goOn) {
            result.reason = "stopped by snapshot hook";
            break;
        }
        if (rules.rmsToleranceVoxels > 0.0 && s.rmsChangeVoxels < rules.rmsToleranceVoxels) {
            result.reason = "RMS change " + fmt(s.rmsChangeVoxels) + " voxels < tolerance " +
                            fmt(rules.rmsToleranceVoxels);
            break;
        }
    }
    return result;
}

}  // namespace curvflow::levelset
