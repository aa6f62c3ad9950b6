// SPDX-License-Identifier: Apache-2.0
/// @file experiments/common/option_groups.h
/// @brief The option groups the `curvflow` commands share, each declared here once:
///
///   InputOptions     --scene --input --grid --iso --inside --voxels
///   EvolverOptions   --method, its parameters (--conductance ... --band-width) and the stop
///                    rules (--iterations --time --rms-tol --energy-growth --volume-loss)
///   FrameOptions     the camera and the frame: --size --view --eye --target --up
///                    --fov-degrees --ortho-width --filters --shading --color-max
///   OutputOptions    --out --save-every
///   TimingOptions    --repeats --no-teem
///   MeasureOptions   --measures
///
/// Each group is a struct holding the values and an `add(app, spec)` that registers its
/// options under one --help heading, with one description per option whatever the command.
/// The spec says which of the group's options a command takes, and the defaults, short names
/// and parse-time checks where commands differ today (--inside: required and checked in
/// probe, "lower" in render, "higher" in smooth, crease and uncertainty). Option names,
/// meanings, defaults and syntax are documented in docs/cli.md; changing the grammar of a
/// shared option is a change in option_groups.cc alone.
#pragma once

#include <CLI/CLI.hpp>
#include <openvdb/openvdb.h>

#include <Eigen/Core>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>

#include "curvature/kernel.h"
#include "experiments/common/inputs.h"
#include "experiments/common/run.h"
#include "levelset/evolver.h"
#include "render/camera.h"
#include "render/render.h"

namespace curvflow::experiments {

/// @brief The --help headings of the shared groups (tests find a group's options by these).
inline constexpr const char* kInputGroup = "Input";
inline constexpr const char* kEvolverGroup = "Evolver";
inline constexpr const char* kFrameGroup = "Camera and frame";
inline constexpr const char* kOutputGroup = "Output";
inline constexpr const char* kTimingGroup = "Timing";
inline constexpr const char* kMeasureGroup = "Measures";

// ---- input -------------------------------------------------------------------------------

/// @brief What a command reads: a file or a procedural scene (experiments/common/inputs.h),
/// and how a scalar volume becomes a surface.
struct InputOptions {
    std::string scene;   ///< --scene NAME[,key=value...]: smooth's alternative to --input
    std::string input;   ///< --input FILE | scene:NAME[,key=value...]
    std::string grid;    ///< --grid: the grid of a .vdb; empty: its first float grid
    double iso = std::numeric_limits<double>::quiet_NaN();  ///< --iso: a scalar volume's isovalue
    std::string inside;  ///< --inside lower|higher
    int voxels = 128;    ///< --voxels: voxels across a mesh's longest side (and scene:patches)

    /// @brief Which input options a command takes, and their defaults there.
    class Spec {
    public:
        Spec& scene();                        ///< also --scene (exactly one of the two given)
        Spec& inputRequired();                ///< --input is required
        Spec& inputDefault(std::string value);
        Spec& iso(double value);              ///< take --iso with this default
        Spec& inside(std::string value);      ///< take --inside with this default
        Spec& insideRequired();               ///< --inside required, lower|higher checked at parse
        Spec& voxels(int value);              ///< take --voxels with this default
        Spec& shortNames();                   ///< -i for --input (probe's, kept for scripts)

    private:
        friend struct InputOptions;
        bool mScene = false, mInputRequired = false, mIso = false, mInside = false,
             mInsideRequired = false, mVoxels = false, mShort = false;
        std::string mInputDefault, mInsideDefault;
        double mIsoDefault = 0.0;
        int mVoxelsDefault = 128;
    };
    void add(CLI::App& app, const Spec& spec);

    /// @brief The input argument: --input, or "scene:" + --scene when that was given.
    std::string source() const;
    /// @brief Load `source` (default: source()) as phase "load"; the file's checksum is
    /// recorded under `role`, its description as parameter input_description.
    LoadedInput load(Manifest& manifest, const std::string& role) const;
    LoadedInput load(Manifest& manifest, const std::string& role, const std::string& source) const;
    /// @brief The level set an evolver runs on (levelSetOf with --iso, --inside), as phase
    /// "to-level-set".
    openvdb::FloatGrid::Ptr levelSet(const LoadedInput& loaded, Manifest& manifest) const;
};

// ---- evolver -----------------------------------------------------------------------------

/// @brief The curvature flow and when it stops: the one conversion of options to
/// levelset::EvolverParams and levelset::StopRules.
struct EvolverOptions {
    std::string method = "iso";
    double conductance = levelset::EvolverParams{}.conductance;
    double dtFactor = levelset::EvolverParams{}.dtFactor;
    int normalIterations = levelset::EvolverParams{}.normalIterations;
    int regularizationIterations = levelset::EvolverParams{}.regularizationIterations;
    int refitIterations = levelset::EvolverParams{}.refitIterations;
    int renormIterations = levelset::EvolverParams{}.renormIterations;
    int renormEvery = levelset::EvolverParams{}.renormEvery;
    int normalEvery = 0;                  ///< used only when --normal-every was given
    std::string renormScheme = "method";  ///< "method": the method's default scheme
    int bandWidth = 0;                    ///< 0: derived from the stencils
    int iterations = 0;
    double time = 0.0;
    double rmsTolerance = levelset::StopRules{}.rmsToleranceVoxels;
    double energyGrowth = levelset::StopRules{}.energyGrowthTolerance;
    double volumeLoss = levelset::StopRules{}.volumeLossTolerance;

    /// @brief Which evolver options a command takes. Always --method, --iterations,
    /// --conductance and --dt-factor.
    class Spec {
    public:
        Spec& method(std::string value);
        Spec& checkMethod();      ///< --method checked against levelset::methodNames() at parse
        Spec& iterations(int value);
        Spec& flowParameters();   ///< the sub-steps, cadences, scheme and band width
        Spec& stopRules();        ///< --time --rms-tol --energy-growth --volume-loss

    private:
        friend struct EvolverOptions;
        std::string mMethod = "iso";
        int mIterations = 0;
        bool mCheckMethod = false, mFlowParameters = false, mStopRules = false;
    };
    void add(CLI::App& app, const Spec& spec);

    /// @brief The evolver's parameters; normalEvery and renormScheme stay unset (the method's
    /// defaults) unless given. @throw ConfigError for an unknown --renorm-scheme
    levelset::EvolverParams params(bool threaded) const;
    /// @brief The stop rules (--iterations as maxIterations).
    levelset::StopRules stopRules() const;

private:
    const CLI::Option* mNormalEveryOption = nullptr;
};

// ---- camera and frame --------------------------------------------------------------------

/// @brief The frame a command renders: its size, the camera and how samples are
/// reconstructed, shaded and coloured.
struct FrameOptions {
    std::string size = "512x512";
    std::string view = "0,0,1";   ///< direction from the framed object's centre to the eye
    std::string up = "0,1,0";
    std::string eye, target;      ///< both or neither; neither: the whole grid is framed
    double fovDegrees = 0.0, orthoWidth = 0.0;
    std::string filters = "bspline3";
    std::string shading = "gooch";
    double colorMax = 0.0;

    /// @brief Which frame options a command takes, and their defaults there. A value given
    /// to fixedView / fixedUp frames the camera without an option for it.
    class Spec {
    public:
        Spec& size(std::string value);
        Spec& view(std::string value);
        Spec& fixedView(std::string value);
        Spec& up(std::string value);
        Spec& fixedUp(std::string value);
        Spec& explicitCamera();  ///< --eye --target --fov-degrees --ortho-width
        Spec& filters();
        Spec& shading();
        Spec& colorMax(double value);
        Spec& shortNames();      ///< -k for --filters (probe's, kept for scripts)

    private:
        friend struct FrameOptions;
        std::optional<std::string> mSize, mView, mUp;
        std::string mFixedView = "0,0,1", mFixedUp = "0,1,0";
        std::optional<double> mColorMax;
        bool mCamera = false, mFilters = false, mShading = false, mShort = false;
    };
    void add(CLI::App& app, const Spec& spec);

    /// @brief --size parsed. @throw ConfigError
    Eigen::Vector2i imageSize() const;
    /// @brief --view parsed. @throw ConfigError
    Eigen::Vector3d viewDirection() const;
    /// @brief --up parsed. @throw ConfigError
    Eigen::Vector3d upVector() const;
    curvature::FilterSet filterSet() const { return curvature::FilterSet::fromSpec(filters); }
    render::Shading shadingMode() const { return render::parseShading(shading); }
    /// @brief --eye/--target with --fov-degrees (default 30) or --ortho-width; without them,
    /// autoCamera framing `grid` from --view. @throw ConfigError
    render::Camera camera(const openvdb::FloatGrid& grid) const;
};

// ---- output ------------------------------------------------------------------------------

/// @brief Where a command writes.
struct OutputOptions {
    std::string out;
    int saveEvery = 0;

    class Spec {
    public:
        Spec& out(std::string value);
        Spec& outRequired();
        Spec& shortNames();  ///< -o for --out (probe's and bench probe's)
        Spec& saveEvery(int value);

    private:
        friend struct OutputOptions;
        std::string mOut;
        std::optional<int> mSaveEvery;
        bool mRequired = false, mShort = false;
    };
    void add(CLI::App& app, const Spec& spec);
    std::filesystem::path path() const { return out; }
};

// ---- timing ------------------------------------------------------------------------------

/// @brief How benchmarks and timed studies repeat their measurements.
struct TimingOptions {
    int repeats = 3;
    bool noTeem = false;

    class Spec {
    public:
        Spec& repeats(int value);
        Spec& checkRepeats();  ///< --repeats must be positive, checked at parse
        Spec& noTeem();

    private:
        friend struct TimingOptions;
        std::optional<int> mRepeats;
        bool mCheck = false, mNoTeem = false;
    };
    void add(CLI::App& app, const Spec& spec);
};

// ---- measures ----------------------------------------------------------------------------

/// @brief Which curvature measures a probe computes (curvature/measure.h).
struct MeasureOptions {
    std::string measures = "k1,k2";

    class Spec {
    public:
        Spec& measures(std::string value);
        Spec& shortNames();  ///< -m for --measures (probe's)

    private:
        friend struct MeasureOptions;
        std::string mMeasures = "k1,k2";
        bool mShort = false;
    };
    void add(CLI::App& app, const Spec& spec);
};

}  // namespace curvflow::experiments
