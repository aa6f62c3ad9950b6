// SPDX-License-Identifier: Apache-2.0
/// @file render/transfer.h
/// @brief Transfer functions on measured values and curvature (paper Sec. 5): 1D/2D tables
/// with named measure axes (bilinear, clamped), colormaps, iso-curvature contour lines, the
/// thickness-controlled contours of Eq. 5, ridge/valley emphasis, and the separable product
///   RGB = g(n.l) * c(kv, v.n) * e(k1, k2),   A = a(value, |g|).
///
/// A TransferFunction is a list of colour stages applied in order to a white base colour
/// (each either multiplies the colour or is composited over it with its own coverage) and a
/// list of opacity stages whose values multiply. Shading g(n.l) is applied by the renderer
/// (render.h). Configure with presets, JSON or code; call prepare() once per render (the
/// renderer does) to build the tables that depend on voxel size and the step (opacity
/// correction); lookups then allocate nothing and throw nothing.
#pragma once

#include <Eigen/Core>

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "curvature/measure.h"

namespace curvflow::render {

/// @brief One axis of a table: the measure it reads and the range its nodes span.
struct Axis {
    curvature::Measure measure = curvature::Measure::Value;
    double lo = 0.0, hi = 1.0;  ///< first and last node; lookups outside are clamped
};

/// @brief A 1D or 2D table of `channels` doubles per node, nodes equally spaced over each
/// axis range, bilinear interpolation, clamped at the ends.
class Table {
public:
    Table() = default;
    /// @param data n * channels values, node-major: data[i * channels + c]
    /// @throw ConfigError (n < 2, lo >= hi, wrong data size, non-finite data)
    static Table make1D(const Axis& a, int n, int channels, std::vector<double> data);
    /// @param data na * nb * channels values, axis a fastest: data[(j * na + i) * channels + c]
    /// @throw ConfigError
    static Table make2D(const Axis& a, const Axis& b, int na, int nb, int channels,
                        std::vector<double> data);

    int dimension() const { return mDim; }  ///< 1 or 2 (0: empty)
    int channels() const { return mChannels; }
    const Axis& axis(int i) const { return mAxis[i]; }
    int size(int i) const { return mN[i]; }
    const std::vector<double>& data() const { return mData; }
    /// @brief Interpolated value at axis coordinates (u ignored by 1D tables).
    /// @param[out] out channels() doubles
    void lookup(double s, double u, double* out) const;
    /// @brief Lookup at the measures of a sample.
    void lookup(const curvature::MeasureValues& m, double* out) const {
        lookup(m[mAxis[0].measure], mDim == 2 ? m[mAxis[1].measure] : 0.0, out);
    }
    /// @brief True when channel 0 is <= 0 at every lookup whose coordinate on axis `i` lies in
    /// [lo, hi], whatever the other coordinate: every node of the cells spanning [lo, hi] is
    /// <= 0 (interpolation then stays <= 0). O(1). False for NaN bounds.
    bool nonPositiveOver(int i, double lo, double hi) const;

private:
    int mDim = 0, mChannels = 0;
    Axis mAxis[2];
    int mN[2] = {1, 1};
    std::vector<double> mData;
    /// Per axis: mPositive[a][k] = how many of the node slices 0..k-1 along axis a hold a
    /// channel-0 value > 0 (prefix counts for nonPositiveOver).
    std::vector<int> mPositive[2];
    void buildPrefix();
};

/// @brief How a colour stage combines with the colour so far.
enum class Blend {
    Multiply,  ///< rgb *= stage rgb (separable product)
    Over,      ///< rgb = mix(rgb, stage rgb, stage coverage): lines and emphasis
};

/// @brief One colour or opacity stage.
struct Stage {
    enum class Kind {
        ColorTable,         ///< table with 3 (RGB, Multiply) or 4 (RGB + coverage, Over) channels
        OpacityTable,       ///< table with 1 channel: opacity per refStepVoxels
        IsoContours,        ///< lines at measure = k * spacing, width in measure units (Fig. 1)
        ThicknessContours,  ///< Eq. 5 over (kv, v.n), thickness T in voxels (Fig. 7), exact
        RidgeValley,        ///< e(k1, k2): lighten ridges, darken valleys (Fig. 9)
        LevoyOpacity,       ///< a(value, |g|) = aMax max(0, 1 - |value - iso| / (w |g|))
    };
    Kind kind = Kind::ColorTable;
    Blend blend = Blend::Multiply;
    Table table;  ///< ColorTable, OpacityTable; RidgeValley's is built by prepare()

    // IsoContours
    curvature::Measure measure = curvature::Measure::Mean;
    double spacing = 0.0;     ///< measure units between lines
    double width = 0.0;       ///< line width, measure units
    Eigen::Vector3d lineColor = Eigen::Vector3d::Zero();          ///< black
    Eigen::Vector3d zeroColor = Eigen::Vector3d(0.1, 0.3, 1.0);   ///< the zero contour: blue
    // ThicknessContours
    double thicknessVoxels = 1.0;  ///< T of Eq. 5, voxels
    // RidgeValley: full emphasis where k1 >= scale (ridge) or k2 <= -scale (valley)
    double scale = 0.0;      ///< 1/world units
    double strength = 0.7;   ///< coverage of the white/black at full emphasis
    // LevoyOpacity
    double iso = 0.0, widthVoxels = 1.0, alphaMax = 1.0;
    /// JSON this stage was made from (presets, colormaps); toJson() writes it instead of the
    /// table. Empty: the table is written out.
    std::string origin;
};

/// @brief Colour and opacity stages (see the file comment).
class TransferFunction {
public:
    TransferFunction() = default;

    /// @brief Colour by one measure through a named colormap over [lo, hi]
    /// ("diverging": magenta-white-green, magenta negative; "sequential"/"viridis"; "gray").
    /// @throw ConfigError
    static TransferFunction colorBy(curvature::Measure m, double lo, double hi,
                                    std::string_view colormap = "auto");
    /// @brief A named preset (see presetNames()); `scale` is the curvature (1/world) that
    /// saturates the colormap, `thicknessVoxels` the contour thickness T.
    /// @throw ConfigError listing the presets
    static TransferFunction preset(std::string_view name, double scale,
                                   double thicknessVoxels = 1.0);
    static std::vector<std::string> presetNames();
    /// @brief Parse the JSON format of docs/render.md. @throw ConfigError, IoError
    static TransferFunction fromJson(const std::string& text);
    static TransferFunction fromJsonFile(const std::filesystem::path& path);
    /// @brief The equivalent JSON (tables written out), for metadata and manifests.
    std::string toJson() const;

    TransferFunction& addColor(Stage s);
    TransferFunction& addOpacity(Stage s);
    const std::vector<Stage>& colorStages() const { return mColor; }
    const std::vector<Stage>& opacityStages() const { return mOpacity; }
    bool hasOpacity() const { return !mOpacity.empty(); }

    /// @brief What the probe must measure for these stages: nothing more.
    curvature::MeasureSet measures() const;
    /// @brief Build voxel-size dependent tables and the opacity-correction exponent
    /// stepWorld / refStepWorld. Called once per render. @throw ConfigError
    void prepare(double voxelSizeWorld, double stepWorld, double refStepWorld);

    /// @brief Base colour (linear RGB, before shading) from the colour stages.
    Eigen::Vector3d color(const curvature::MeasureValues& m) const;
    /// @brief Opacity per reference step (product of the opacity stages; 1 when none).
    double opacity(const curvature::MeasureValues& m) const;
    /// @brief opacity() corrected for the step: 1 - (1 - a)^(step/refStep).
    double correctedOpacity(const curvature::MeasureValues& m) const;
    /// @brief True when opacity() is 0 for every sample whose value lies in [lo, hi], whatever
    /// its other measures: some opacity table over Value is <= 0 on that whole range. The
    /// volume renderer skips such cells without probing them (exact: same image). False when
    /// no stage decides it from the value alone (Levoy ramps depend on |g|).
    bool opacityZeroOverValues(double lo, double hi) const;

private:
    std::vector<Stage> mColor, mOpacity;
    double mStepRatio = 1.0;
    double mVoxelSizeWorld = 0.0;
};

/// @brief Named colormap as a 1D RGB table over [lo, hi] on measure m. @throw ConfigError
Table colormapTable(std::string_view name, curvature::Measure m, double lo, double hi,
                    int nodes = 256);
std::vector<std::string> colormapNames();

/// @brief Eq. 5: coverage 1 where |v.n| <= sqrt(T kv (2 - T kv)) with kv clamped to [0, 1/T]
/// (T in world units), else 0.
double thicknessContour(double kv, double ndotv, double thicknessWorld);

}  // namespace curvflow::render
