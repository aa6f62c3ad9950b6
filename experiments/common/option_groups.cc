// SPDX-License-Identifier: Apache-2.0
#include "experiments/common/option_groups.h"

#include "curvature/measure.h"
#include "curvature/util/error.h"
#include "experiments/common/options.h"
#include "levelset/narrow_band.h"

namespace curvflow::experiments {

// Every option of a group captures its default as it is registered (capture_default_str), so
// that --help shows it and Manifest::recordOptions records it in every command.

namespace {

std::string joined(const std::vector<std::string>& names, const char* separator) {
    std::string s;
    for (const std::string& n : names) s += (s.empty() ? "" : separator) + n;
    return s;
}

/// "--name" or "--name,-x" when the command keeps the short form.
std::string optionName(const char* name, bool withShort, const char* shortName) {
    return withShort ? std::string(name) + "," + shortName : std::string(name);
}

}  // namespace

// ---- input -------------------------------------------------------------------------------

InputOptions::Spec& InputOptions::Spec::scene() { mScene = true; return *this; }
InputOptions::Spec& InputOptions::Spec::inputRequired() { mInputRequired = true; return *this; }
InputOptions::Spec& InputOptions::Spec::inputDefault(std::string value) {
    mInputDefault = std::move(value);
    return *this;
}
InputOptions::Spec& InputOptions::Spec::iso(double value) {
    mIso = true;
    mIsoDefault = value;
    return *this;
}
InputOptions::Spec& InputOptions::Spec::inside(std::string value) {
    mInside = true;
    mInsideDefault = std::move(value);
    return *this;
}
InputOptions::Spec& InputOptions::Spec::insideRequired() {
    mInside = mInsideRequired = true;
    mInsideDefault.clear();
    return *this;
}
InputOptions::Spec& InputOptions::Spec::voxels(int value) {
    mVoxels = true;
    mVoxelsDefault = value;
    return *this;
}
InputOptions::Spec& InputOptions::Spec::shortNames() { mShort = true; return *this; }

void InputOptions::add(CLI::App& app, const Spec& spec) {
    input = spec.mInputDefault;
    inside = spec.mInsideDefault;
    if (spec.mIso) iso = spec.mIsoDefault;
    voxels = spec.mVoxelsDefault;
    if (spec.mScene) {
        app.add_option("--scene", scene,
                       "procedural scene NAME[,voxels=N,noise=A,seed=S,band=W] (sphere, torus, "
                       "csg): the same as --input scene:NAME[,...]")
            ->capture_default_str()->group(kInputGroup);
    }
    CLI::Option* in = app.add_option(
        optionName("--input", spec.mShort, "-i"), input,
        "a .vdb grid, a scalar volume (.nrrd/.nhdr/.nii/.inr, with --iso where a level set is "
        "needed), a mesh (.obj/.ply/.off) or scene:NAME[,key=value...]");
    in->capture_default_str()->group(kInputGroup);
    if (spec.mInputRequired) in->required();
    app.add_option("--grid", grid, "grid name in a .vdb (default: the first float grid)")
        ->capture_default_str()->group(kInputGroup);
    if (spec.mIso) {
        app.add_option("--iso", iso, "isovalue of the surface in a scalar volume (a level set's "
                                     "surface is its zero)")
            ->capture_default_str()->group(kInputGroup);
    }
    if (spec.mInside) {
        CLI::Option* o = app.add_option(
            "--inside", inside,
            "which side is inside: lower (SDFs: negative inside) or higher (CT: dense inside; "
            "Teem's sign)");
        o->capture_default_str()->group(kInputGroup);
        if (spec.mInsideRequired) o->required()->check(CLI::IsMember({"lower", "higher"}));
    }
    if (spec.mVoxels) {
        app.add_option("--voxels", voxels,
                       "voxels across a mesh input's longest side (and across scene:patches)")
            ->capture_default_str()->group(kInputGroup);
    }
}

std::string InputOptions::source() const { return scene.empty() ? input : "scene:" + scene; }

LoadedInput InputOptions::load(Manifest& manifest, const std::string& role) const {
    return load(manifest, role, source());
}

LoadedInput InputOptions::load(Manifest& manifest, const std::string& role,
                               const std::string& from) const {
    LoadedInput in = manifest.phase("load", [&] { return loadInput(from, grid, voxels); });
    if (!in.file.empty()) manifest.addInput(in.file, role);
    manifest.setParameter("input_description", in.description);
    return in;
}

openvdb::FloatGrid::Ptr InputOptions::levelSet(const LoadedInput& loaded,
                                               Manifest& manifest) const {
    return manifest.phase("to-level-set", [&] { return levelSetOf(loaded, iso, inside); });
}

// ---- evolver -----------------------------------------------------------------------------

EvolverOptions::Spec& EvolverOptions::Spec::method(std::string value) {
    mMethod = std::move(value);
    return *this;
}
EvolverOptions::Spec& EvolverOptions::Spec::checkMethod() { mCheckMethod = true; return *this; }
EvolverOptions::Spec& EvolverOptions::Spec::iterations(int value) {
    mIterations = value;
    return *this;
}
EvolverOptions::Spec& EvolverOptions::Spec::flowParameters() { mFlowParameters = true; return *this; }
EvolverOptions::Spec& EvolverOptions::Spec::stopRules() { mStopRules = true; return *this; }

void EvolverOptions::add(CLI::App& app, const Spec& spec) {
    method = spec.mMethod;
    iterations = spec.mIterations;
    auto option = [&](const char* name, auto& value, const std::string& text) {
        return app.add_option(name, value, text)->capture_default_str()->group(kEvolverGroup);
    };
    CLI::Option* m = option("--method", method, "the flow: mcf, iso, aniso or fourth");
    if (spec.mCheckMethod) m->check(CLI::IsMember(levelset::methodNames()));
    option("--iterations", iterations, "stop after N iterations");
    if (spec.mStopRules) option("--time", time, "stop at simulated time T (world units^2)");
    option("--conductance", conductance,
           "aniso: edge-stopping conductance mu (normal variation per voxel)");
    option("--dt-factor", dtFactor, "time step as a fraction of the stability bound");
    if (spec.mFlowParameters) {
        option("--normal-iterations", normalIterations, "iso/aniso: normal diffusion sub-steps");
        option("--regularization-iterations", regularizationIterations,
               "aniso: isotropic sub-steps before measuring the conductance");
        option("--refit-iterations", refitIterations, "iso/aniso: refit sub-steps");
        option("--renorm-iterations", renormIterations,
               "Eikonal renormalisation iterations per step (LevelSetTracker)");
        option("--renorm-every", renormEvery,
               "iso/aniso: renormalise after every K-th iteration (and when the interface nears "
               "the band's edge)");
        mNormalEveryOption =
            option("--normal-every", normalEvery,
                   "iso/aniso: process the normals every K-th iteration and only refit phi to "
                   "them in between (ITK's schedule; 1: every iteration); default (method): 4 "
                   "for iso, 1 otherwise")
                ->default_str("method");
        option("--renorm-scheme", renormScheme,
               "upwind scheme of the renormalisation: hjweno5, second (cheaper, more "
               "dissipative) or first; default (method): second for iso (lower error there), "
               "hjweno5 otherwise");
        option("--band-width", bandWidth, "band half-width in voxels (0: derived)");
    }
    if (spec.mStopRules) {
        option("--rms-tol", rmsTolerance, "stop when the RMS change falls below (voxels)");
        option("--energy-growth", energyGrowth,
               "diverged when energy exceeds (1 + this) x its minimum so far");
        option("--volume-loss", volumeLoss,
               "collapsed when the volume changes by more than this fraction");
    }
}

levelset::EvolverParams EvolverOptions::params(bool threaded) const {
    levelset::EvolverParams p;
    p.conductance = conductance;
    p.dtFactor = dtFactor;
    p.normalIterations = normalIterations;
    p.regularizationIterations = regularizationIterations;
    p.refitIterations = refitIterations;
    p.renormIterations = renormIterations;
    p.renormEvery = renormEvery;
    if (mNormalEveryOption && mNormalEveryOption->count() > 0) p.normalEvery = normalEvery;
    if (renormScheme != "method") p.renormScheme = levelset::parseRenormScheme(renormScheme);
    p.halfWidthVoxels = bandWidth;
    p.threaded = threaded;
    return p;
}

levelset::StopRules EvolverOptions::stopRules() const {
    levelset::StopRules r;
    r.maxIterations = iterations;
    r.maxTime = time;
    r.rmsToleranceVoxels = rmsTolerance;
    r.energyGrowthTolerance = energyGrowth;
    r.volumeLossTolerance = volumeLoss;
    return r;
}

// ---- camera and frame --------------------------------------------------------------------

FrameOptions::Spec& FrameOptions::Spec::size(std::string value) {
    mSize = std::move(value);
    return *this;
}
FrameOptions::Spec& FrameOptions::Spec::view(std::string value) {
    mView = std::move(value);
    return *this;
}
FrameOptions::Spec& FrameOptions::Spec::fixedView(std::string value) {
    mFixedView = std::move(value);
    return *this;
}
FrameOptions::Spec& FrameOptions::Spec::up(std::string value) {
    mUp = std::move(value);
    return *this;
}
FrameOptions::Spec& FrameOptions::Spec::fixedUp(std::string value) {
    mFixedUp = std::move(value);
    return *this;
}
FrameOptions::Spec& FrameOptions::Spec::explicitCamera() { mCamera = true; return *this; }
FrameOptions::Spec& FrameOptions::Spec::filters() { mFilters = true; return *this; }
FrameOptions::Spec& FrameOptions::Spec::shading() { mShading = true; return *this; }
FrameOptions::Spec& FrameOptions::Spec::colorMax(double value) {
    mColorMax = value;
    return *this;
}
FrameOptions::Spec& FrameOptions::Spec::shortNames() { mShort = true; return *this; }

void FrameOptions::add(CLI::App& app, const Spec& spec) {
    view = spec.mView.value_or(spec.mFixedView);
    up = spec.mUp.value_or(spec.mFixedUp);
    auto option = [&](const std::string& name, auto& value, const std::string& text) {
        return app.add_option(name, value, text)->capture_default_str()->group(kFrameGroup);
    };
    if (spec.mSize) {
        size = *spec.mSize;
        option("--size", size, "image size WxH");
    }
    if (spec.mView) option("--view", view, "direction from the object's centre to the eye x,y,z");
    if (spec.mCamera) {
        option("--eye", eye, "camera position x,y,z (world)");
        option("--target", target, "look-at point x,y,z (world)");
    }
    if (spec.mUp) option("--up", up, "up vector x,y,z");
    if (spec.mCamera) {
        option("--fov-degrees", fovDegrees, "perspective vertical field of view (default 30)");
        option("--ortho-width", orthoWidth, "orthographic image width (world units)");
    }
    if (spec.mFilters) {
        option(optionName("--filters", spec.mShort, "-k"), filters,
               "filter set: " + joined(curvature::namedFilterSets(), ", ") +
                   ", or 'value/d1/d2' kernel specs");
    }
    if (spec.mShading) option("--shading", shading, "gooch, phong or none");
    if (spec.mColorMax) {
        colorMax = *spec.mColorMax;
        option("--color-max", colorMax,
               "curvature at the top of the colour map (which curvature, in which unit: see the "
               "command's description)");
    }
}

Eigen::Vector2i FrameOptions::imageSize() const { return parseSize(size); }
Eigen::Vector3d FrameOptions::viewDirection() const { return parseVec3(view, "--view"); }
Eigen::Vector3d FrameOptions::upVector() const { return parseVec3(up, "--up"); }

render::Camera FrameOptions::camera(const openvdb::FloatGrid& grid) const {
    const Eigen::Vector2i pixels = imageSize();
    const Eigen::Vector3d upDir = upVector();
    if (eye.empty() || target.empty()) {
        CF_CHECK(ConfigError, eye.empty() && target.empty(),
                 "give both --eye and --target, or neither (then the whole grid is framed)");
        return autoCamera(grid, viewDirection(), upDir, pixels);
    }
    const Eigen::Vector3d from = parseVec3(eye, "--eye"), at = parseVec3(target, "--target");
    return orthoWidth > 0.0
               ? render::Camera::orthographic(from, at, upDir, orthoWidth, pixels)
               : render::Camera::perspective(from, at, upDir, fovDegrees > 0.0 ? fovDegrees : 30.0,
                                             pixels);
}

// ---- output ------------------------------------------------------------------------------

OutputOptions::Spec& OutputOptions::Spec::out(std::string value) {
    mOut = std::move(value);
    return *this;
}
OutputOptions::Spec& OutputOptions::Spec::outRequired() { mRequired = true; return *this; }
OutputOptions::Spec& OutputOptions::Spec::shortNames() { mShort = true; return *this; }
OutputOptions::Spec& OutputOptions::Spec::saveEvery(int value) {
    mSaveEvery = value;
    return *this;
}

void OutputOptions::add(CLI::App& app, const Spec& spec) {
    out = spec.mOut;
    CLI::Option* o = app.add_option(optionName("--out", spec.mShort, "-o"), out,
                                    "output folder; render and probe: the output file (.exr; "
                                    ".csv or .nrrd), with manifest.json beside it");
    o->capture_default_str()->group(kOutputGroup);
    if (spec.mRequired) o->required();
    if (spec.mSaveEvery) {
        saveEvery = *spec.mSaveEvery;
        app.add_option("--save-every", saveEvery,
                       "write snapshots/NNNN.vdb every K iterations (0: none)")
            ->capture_default_str()->group(kOutputGroup);
    }
}

// ---- timing ------------------------------------------------------------------------------

TimingOptions::Spec& TimingOptions::Spec::repeats(int value) {
    mRepeats = value;
    return *this;
}
TimingOptions::Spec& TimingOptions::Spec::checkRepeats() { mCheck = true; return *this; }
TimingOptions::Spec& TimingOptions::Spec::noTeem() { mNoTeem = true; return *this; }

void TimingOptions::add(CLI::App& app, const Spec& spec) {
    if (spec.mRepeats) {
        repeats = *spec.mRepeats;
        CLI::Option* o = app.add_option(
            "--repeats", repeats, "timed repetitions (bench render reports their median, the "
                                  "others their best)");
        o->capture_default_str()->group(kTimingGroup);
        if (spec.mCheck) o->check(CLI::PositiveNumber);
    }
    if (spec.mNoTeem) {
        app.add_flag("--no-teem", noTeem,
                     "do not run Teem's program (teem-gprobe, teem-miter) even where it is "
                     "installed")
            ->group(kTimingGroup);
    }
}

// ---- measures ----------------------------------------------------------------------------

MeasureOptions::Spec& MeasureOptions::Spec::measures(std::string value) {
    mMeasures = std::move(value);
    return *this;
}
MeasureOptions::Spec& MeasureOptions::Spec::shortNames() { mShort = true; return *this; }

void MeasureOptions::add(CLI::App& app, const Spec& spec) {
    measures = spec.mMeasures;
    app.add_option(optionName("--measures", spec.mShort, "-m"), measures,
                   "comma-separated measures: " + joined(curvature::measureNames(), ","))
        ->capture_default_str()->group(kMeasureGroup);
}

}  // namespace curvflow::experiments
