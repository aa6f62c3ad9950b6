// SPDX-License-Identifier: Apache-2.0
/// @file curvature/fields.h
/// @brief Analytic reference fields with exact value, gradient and Hessian (the oracles of the
/// probe and measure tests, the filter studies and the benchmarks), and a sampler that writes
/// any of them into an openvdb::FloatGrid under any affine index-to-world map, densely or as
/// a narrow band.
///
/// Fields are evaluated in world space. Conventions: the SDFs are negative inside (Inside::Lower);
/// Marschner–Lobb is the classic test volume (DESIGN.md), its 0.5 isosurface the usual one.
/// Virtual calls are fine here: sampling is setup, not a hot path.
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>

#include <array>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace curvflow::curvature {

/// @brief Exact value and derivatives of a field at a point (world space).
struct FieldSample {
    double value = 0.0;
    Eigen::Vector3d gradient = Eigen::Vector3d::Zero();
    Eigen::Matrix3d hessian = Eigen::Matrix3d::Zero();
};

/// @brief A scalar field on R^3 with exact derivatives.
class Field {
public:
    virtual ~Field() = default;
    virtual FieldSample eval(const Eigen::Vector3d& xWorld) const = 0;
    virtual double value(const Eigen::Vector3d& xWorld) const { return eval(xWorld).value; }
    virtual std::string name() const = 0;
};

/// @brief Marschner & Lobb (1994) on [-1,1]^3:
/// rho = (1 - sin(pi z/2) + a (1 + cos(2 pi fM cos(pi r/2)))) / (2 (1 + a)), r = sqrt(x^2+y^2).
class MarschnerLobb : public Field {
public:
    explicit MarschnerLobb(double fM = 6.0, double alpha = 0.25) : mFM(fM), mAlpha(alpha) {}
    FieldSample eval(const Eigen::Vector3d& x) const override;
    double value(const Eigen::Vector3d& x) const override;
    std::string name() const override { return "marschner-lobb"; }

private:
    double mFM, mAlpha;
};

/// @brief |x - c| - r. Curvature of the level set through x: k1 = k2 = 1/|x - c|.
class SphereSdf : public Field {
public:
    SphereSdf(const Eigen::Vector3d& center, double radius) : mCenter(center), mRadius(radius) {}
    FieldSample eval(const Eigen::Vector3d& x) const override;
    std::string name() const override { return "sphere"; }

private:
    Eigen::Vector3d mCenter;
    double mRadius;
};

/// @brief Infinite cylinder: distance to the axis (through `point`, along `axis`) minus r.
/// k1 = 1/d, k2 = 0 (d the distance to the axis).
class CylinderSdf : public Field {
public:
    CylinderSdf(const Eigen::Vector3d& point, const Eigen::Vector3d& axis, double radius);
    FieldSample eval(const Eigen::Vector3d& x) const override;
    std::string name() const override { return "cylinder"; }

private:
    Eigen::Vector3d mPoint, mAxis;
    double mRadius;
};

/// @brief Torus around `axis` through `center`, major radius R, minor radius r:
/// sqrt((rho - R)^2 + h^2) - r (rho: distance from the axis, h: height along it).
/// On the level set through x, with s = sqrt((rho - R)^2 + h^2): k = 1/s (around the tube) and
/// (rho - R)/(s rho) (around the axis).
class TorusSdf : public Field {
public:
    TorusSdf(const Eigen::Vector3d& center, const Eigen::Vector3d& axis, double majorRadius,
             double minorRadius);
    FieldSample eval(const Eigen::Vector3d& x) const override;
    std::string name() const override { return "torus"; }
    /// @brief Exact principal curvatures (k1 >= k2) of the level set through x.
    void curvatures(const Eigen::Vector3d& x, double& k1, double& k2) const;

private:
    Eigen::Vector3d mCenter, mAxis;
    double mMajor, mMinor;
};

/// @brief Implicit (not distance) ellipsoid: (x/a)^2 + (y/b)^2 + (z/c)^2 - 1 about `center`,
/// axis-aligned; negative inside. Its zero set has the closed-form curvatures below.
class EllipsoidImplicit : public Field {
public:
    EllipsoidImplicit(const Eigen::Vector3d& center, const Eigen::Vector3d& semiAxes)
        : mCenter(center), mAxes(semiAxes) {}
    FieldSample eval(const Eigen::Vector3d& x) const override;
    std::string name() const override { return "ellipsoid"; }
    /// @brief Mean (k1+k2)/2 and Gaussian k1 k2 curvature of the zero set at a point on it.
    void surfaceCurvatures(const Eigen::Vector3d& x, double& mean, double& gauss) const;

private:
    Eigen::Vector3d mCenter, mAxes;
};

/// @brief A polynomial of degree <= 4 in x, y, z: sum c_ijk x^i y^j z^k, i + j + k <= 4.
class Polynomial : public Field {
public:
    static constexpr int kMaxDegree = 4;
    Polynomial() { mCoef.fill(0.0); }
    /// @brief Coefficient of x^i y^j z^k (i + j + k <= 4).
    double& coef(int i, int j, int k) { return mCoef[index(i, j, k)]; }
    double coef(int i, int j, int k) const { return mCoef[index(i, j, k)]; }
    /// @brief Random coefficients in [-1, 1] for every monomial of total degree <= degree.
    static Polynomial random(int degree, unsigned seed);
    int degree() const;
    FieldSample eval(const Eigen::Vector3d& x) const override;
    std::string name() const override { return "polynomial"; }

private:
    static int index(int i, int j, int k) { return (i * 5 + j) * 5 + k; }
    std::array<double, 125> mCoef;
};

/// @brief Fig. 8's test surface: an n x n grid of quadratic patches, the zero set of
/// f = (z - X(x) - Y(y)) / L, a height field z = X(x) + Y(y) (an "egg crate").
///
/// Patch (i, j) (0 <= i, j < n) is centred at (c_i, c_j, h_ij) with c_i = (i - (n-1)/2) pitch;
/// inside its core |x - c_i|, |y - c_j| <= core the height is exactly
/// h_ij - (kappa_i (x - c_i)^2 + kappa_j (y - c_j)^2) / 2, kappa_i = -K + 2 K i / (n - 1), so
/// the gradient at the centre is vertical and the principal curvatures there are exactly
/// kappa_i and kappa_j (positive = convex towards +z, like a sphere SDF with Inside::Lower:
/// domes positive, bowls negative, saddles mixed, cylinders and the flat patch with zeros).
/// Away from the centre the curvature is that of the graph (it drifts by the slope, at most
/// K core). Between cores the 1D slope X' is the cubic Hermite blend of the neighbouring
/// cores' slopes over a gutter of width pitch - 2 core (X is C2: value, gradient and Hessian
/// continuous and exact everywhere); beyond the outer gutters the surface is flat.
/// L = sqrt(1 + 2 max|X'|^2) makes |grad f| <= 1, so |f| never exceeds the distance to the
/// surface (safe for sphere tracing); grad f points up (+z: outside, Inside::Lower).
class QuadraticPatches : public Field {
public:
    /// @throw ConfigError unless n >= 1, K finite, pitch > 0, 0 < core < pitch / 2
    QuadraticPatches(int n = 5, double maxCurvature = 1.0, double pitch = 1.0, double core = 0.3);
    FieldSample eval(const Eigen::Vector3d& x) const override;
    double value(const Eigen::Vector3d& x) const override;
    std::string name() const override { return "patches"; }

    int count() const { return mN; }
    double pitch() const { return mPitch; }
    double core() const { return mCore; }
    /// @brief kappa_i: the patch's curvature along x (column i) or y (row j).
    double curvature(int i) const;
    /// @brief The point of patch (i, j) where its curvatures are exactly (kappa_i, kappa_j).
    Eigen::Vector3d center(int i, int j) const;
    /// @brief Half-width of the non-flat part in x and y: (n + 1) pitch / 2 - core.
    double halfExtent() const;
    /// @brief Lowest and highest height of the surface.
    std::pair<double, double> heightRange() const;

private:
    /// One polynomial piece of the 1D slope X'(s) = d0 + d1 s + d2 s^2 + d3 s^3, s = x - x0.
    struct Piece {
        double x0 = 0.0, h0 = 0.0;
        double d[4] = {0, 0, 0, 0};
    };
    /// X, X', X'' at x.
    void profile(double x, double& v, double& d1, double& d2) const;

    int mN;
    double mK, mPitch, mCore, mScale = 1.0;
    std::vector<Piece> mPieces;  ///< sorted by x0; X' = 0 and X = h0 of the last before them
};

/// @brief The affine map xWorld = A xIndex + t as an OpenVDB transform (simplified to a
/// scale/translate map when A is diagonal). @throw ConfigError when A is singular
openvdb::math::Transform::Ptr makeTransform(const Eigen::Matrix3d& worldFromIndexLinear,
                                            const Eigen::Vector3d& worldOrigin);

/// @brief Node-centred box: n^3 samples with index 0 at `lo` and index n-1 at `hi`
/// (Marschner–Lobb 41^3 on [-1,1]^3: spacing 0.05).
openvdb::math::Transform::Ptr boxTransform(int n, const Eigen::Vector3d& lo,
                                           const Eigen::Vector3d& hi);

/// @brief How to sample a field into a grid.
struct SampleOptions {
    /// > 0: narrow band: only voxels with |value| <= bandWidth are active (a level set: values
    /// elsewhere are clamped to +-bandWidth, tiles sign-flood-filled, background +bandWidth).
    /// <= 0: every voxel of the box active.
    double bandWidth = 0.0;
    float background = 0.0f;  ///< background of a dense grid
    std::string gridName;     ///< default: the field's name
};

/// @brief Sample `field` at the world position of every voxel of index box `bbox`
/// (inclusive) under `xform`, in parallel. @throw ConfigError on an empty box
openvdb::FloatGrid::Ptr sampleField(const Field& field, const openvdb::math::Transform& xform,
                                    const openvdb::CoordBBox& bbox,
                                    const SampleOptions& options = {});
/// @brief sampleField on the n^3 node-centred box [lo, hi] (index 0 .. n-1).
openvdb::FloatGrid::Ptr sampleFieldOnBox(const Field& field, int n, const Eigen::Vector3d& lo,
                                         const Eigen::Vector3d& hi,
                                         const SampleOptions& options = {});

}  // namespace curvflow::curvature
