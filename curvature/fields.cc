// SPDX-License-Identifier: Apache-2.0
/// @file curvature/fields.cc
/// @brief Analytic fields with exact derivatives, and sampling them into FloatGrids.
#include "curvature/fields.h"

#include <openvdb/math/Maps.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <tbb/parallel_for.h>

#include <Eigen/Geometry>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "curvature/util/error.h"

namespace curvflow::curvature {

namespace {
constexpr double kPi = 3.14159265358979323846;
}

// ---- Marschner–Lobb ----

double MarschnerLobb::value(const Eigen::Vector3d& x) const {
    const double r = std::sqrt(x[0] * x[0] + x[1] * x[1]);
    return (1.0 - std::sin(kPi * x[2] / 2.0) +
            mAlpha * (1.0 + std::cos(2.0 * kPi * mFM * std::cos(kPi * r / 2.0)))) /
           (2.0 * (1.0 + mAlpha));
}

FieldSample MarschnerLobb::eval(const Eigen::Vector3d& x) const {
    FieldSample s;
    const double c = 1.0 / (2.0 * (1.0 + mAlpha));
    const double r = std::sqrt(x[0] * x[0] + x[1] * x[1]);
    // h(r) = a cos(phi(r)), phi = 2 pi fM cos(pi r/2)
    const double phi = 2.0 * kPi * mFM * std::cos(kPi * r / 2.0);
    const double dphi = -kPi * kPi * mFM * std::sin(kPi * r / 2.0);
    const double ddphi = -0.5 * kPi * kPi * kPi * mFM * std::cos(kPi * r / 2.0);
    const double sphi = std::sin(phi), cphi = std::cos(phi);
    const double dh = -mAlpha * sphi * dphi;
    const double ddh = -mAlpha * (cphi * dphi * dphi + sphi * ddphi);
    s.value = c * (1.0 - std::sin(kPi * x[2] / 2.0) + mAlpha * (1.0 + cphi));
    // z part: -sin(pi z/2)
    s.gradient[2] = c * (-0.5 * kPi * std::cos(kPi * x[2] / 2.0));
    s.hessian(2, 2) = c * (0.25 * kPi * kPi * std::sin(kPi * x[2] / 2.0));
    // radial part in (x, y): grad = h' u, Hess = h'' u u^T + (h'/r)(I - u u^T)
    double ux = 0.0, uy = 0.0, dhOverR;
    if (r > 1e-7) {
        ux = x[0] / r;
        uy = x[1] / r;
        dhOverR = dh / r;
    } else {
        dhOverR = ddh;  // h'(0) = 0: h'/r -> h''(0); the block is isotropic
    }
    s.gradient[0] = c * dh * ux;
    s.gradient[1] = c * dh * uy;
    s.hessian(0, 0) = c * (ddh * ux * ux + dhOverR * (1.0 - ux * ux));
    s.hessian(1, 1) = c * (ddh * uy * uy + dhOverR * (1.0 - uy * uy));
    s.hessian(0, 1) = s.hessian(1, 0) = c * (ddh - dhOverR) * ux * uy;
    if (r <= 1e-7) {
        s.hessian(0, 0) = s.hessian(1, 1) = c * ddh;
        s.hessian(0, 1) = s.hessian(1, 0) = 0.0;
    }
    return s;
}

// ---- SDFs ----

FieldSample SphereSdf::eval(const Eigen::Vector3d& x) const {
    FieldSample s;
    const Eigen::Vector3d d = x - mCenter;
    const double len = d.norm();
    s.value = len - mRadius;
    if (len > 0.0) {
        s.gradient = d / len;
        s.hessian = (Eigen::Matrix3d::Identity() - s.gradient * s.gradient.transpose()) / len;
    }
    return s;
}

CylinderSdf::CylinderSdf(const Eigen::Vector3d& point, const Eigen::Vector3d& axis, double radius)
    : mPoint(point), mAxis(axis.normalized()), mRadius(radius) {
    CF_CHECK(ConfigError, axis.norm() > 0.0, "cylinder: zero axis");
}

FieldSample CylinderSdf::eval(const Eigen::Vector3d& x) const {
    FieldSample s;
    const Eigen::Vector3d q = x - mPoint;
    const Eigen::Vector3d d = q - mAxis * mAxis.dot(q);
    const double len = d.norm();
    s.value = len - mRadius;
    if (len > 0.0) {
        s.gradient = d / len;
        const Eigen::Matrix3d Pa = Eigen::Matrix3d::Identity() - mAxis * mAxis.transpose();
        s.hessian = (Pa - s.gradient * s.gradient.transpose()) / len;
    }
    return s;
}

TorusSdf::TorusSdf(const Eigen::Vector3d& center, const Eigen::Vector3d& axis, double majorRadius,
                   double minorRadius)
    : mCenter(center), mAxis(axis.normalized()), mMajor(majorRadius), mMinor(minorRadius) {
    CF_CHECK(ConfigError, axis.norm() > 0.0, "torus: zero axis");
}

FieldSample TorusSdf::eval(const Eigen::Vector3d& x) const {
    FieldSample s;
    const Eigen::Vector3d q = x - mCenter;
    const double h = mAxis.dot(q);
    const Eigen::Vector3d p = q - h * mAxis;
    const double rho = p.norm();
    if (!(rho > 0.0)) {  // on the axis: value only
        s.value = std::sqrt(mMajor * mMajor + h * h) - mMinor;
        return s;
    }
    const Eigen::Vector3d e = p / rho;
    const Eigen::Vector3d w = (rho - mMajor) * e + h * mAxis;
    const double len = w.norm();
    s.value = len - mMinor;
    if (len > 0.0) {
        s.gradient = w / len;
        // H = (I - g g^T - (R/rho) t t^T)/s, t = a x e (around the axis)
        const Eigen::Vector3d t = mAxis.cross(e);
        s.hessian = (Eigen::Matrix3d::Identity() - s.gradient * s.gradient.transpose() -
                     (mMajor / rho) * t * t.transpose()) / len;
    }
    return s;
}

void TorusSdf::curvatures(const Eigen::Vector3d& x, double& k1, double& k2) const {
    const Eigen::Vector3d q = x - mCenter;
    const double h = mAxis.dot(q);
    const double rho = (q - h * mAxis).norm();
    const double s = std::sqrt((rho - mMajor) * (rho - mMajor) + h * h);
    const double kTube = 1.0 / s, kAxis = (rho - mMajor) / (s * rho);
    k1 = std::max(kTube, kAxis);
    k2 = std::min(kTube, kAxis);
}

FieldSample EllipsoidImplicit::eval(const Eigen::Vector3d& x) const {
    FieldSample s;
    const Eigen::Vector3d d = x - mCenter;
    s.value = -1.0;
    for (int i = 0; i < 3; ++i) {
        const double inv2 = 1.0 / (mAxes[i] * mAxes[i]);
        s.value += d[i] * d[i] * inv2;
        s.gradient[i] = 2.0 * d[i] * inv2;
        s.hessian(i, i) = 2.0 * inv2;
    }
    return s;
}

void EllipsoidImplicit::surfaceCurvatures(const Eigen::Vector3d& x, double& mean,
                                          double& gauss) const {
    const Eigen::Vector3d d = x - mCenter;
    const double a2 = mAxes[0] * mAxes[0], b2 = mAxes[1] * mAxes[1], c2 = mAxes[2] * mAxes[2];
    const double h2 = d[0] * d[0] / (a2 * a2) + d[1] * d[1] / (b2 * b2) + d[2] * d[2] / (c2 * c2);
    const double abc2 = a2 * b2 * c2;
    gauss = 1.0 / (abc2 * h2 * h2);
    mean = (a2 + b2 + c2 - d.squaredNorm()) / (2.0 * abc2 * std::pow(h2, 1.5));  // convex > 0
}

// ---- polynomial ----

Polynomial Polynomial::random(int degree, unsigned seed) {
    CF_CHECK(ConfigError, degree >= 0 && degree <= kMaxDegree, "polynomial degree ", degree,
             " not in [0, ", kMaxDegree, "]");
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    Polynomial p;
    for (int i = 0; i <= degree; ++i)
        for (int j = 0; i + j <= degree; ++j)
            for (int k = 0; i + j + k <= degree; ++k) p.coef(i, j, k) = u(rng);
    return p;
}

int Polynomial::degree() const {
    int d = 0;
    for (int i = 0; i <= kMaxDegree; ++i)
        for (int j = 0; i + j <= kMaxDegree; ++j)
            for (int k = 0; i + j + k <= kMaxDegree; ++k)
                if (coef(i, j, k) != 0.0) d = std::max(d, i + j + k);
    return d;
}

FieldSample Polynomial::eval(const Eigen::Vector3d& x) const {
    // powers and their first two derivatives per axis: P[a][n] = x_a^n, D1 = n x^(n-1), ...
    double P[3][kMaxDegree + 1], D1[3][kMaxDegree + 1], D2[3][kMaxDegree + 1];
    for (int a = 0; a < 3; ++a) {
        for (int n = 0; n <= kMaxDegree; ++n) {
            P[a][n] = std::pow(x[a], n);
            D1[a][n] = n >= 1 ? n * std::pow(x[a], n - 1) : 0.0;
            D2[a][n] = n >= 2 ? n * (n - 1) * std::pow(x[a], n - 2) : 0.0;
        }
    }
    FieldSample s;
    for (int i = 0; i <= kMaxDegree; ++i) {
        for (int j = 0; i + j <= kMaxDegree; ++j) {
            for (int k = 0; i + j + k <= kMaxDegree; ++k) {
                const double c = coef(i, j, k);
                if (c == 0.0) continue;
                s.value += c * P[0][i] * P[1][j] * P[2][k];
                s.gradient[0] += c * D1[0][i] * P[1][j] * P[2][k];
                s.gradient[1] += c * P[0][i] * D1[1][j] * P[2][k];
                s.gradient[2] += c * P[0][i] * P[1][j] * D1[2][k];
                s.hessian(0, 0) += c * D2[0][i] * P[1][j] * P[2][k];
                s.hessian(1, 1) += c * P[0][i] * D2[1][j] * P[2][k];
                s.hessian(2, 2) += c * P[0][i] * P[1][j] * D2[2][k];
                s.hessian(0, 1) += c * D1[0][i] * D1[1][j] * P[2][k];
                s.hessian(0, 2) += c * D1[0][i] * P[1][j] * D1[2][k];
                s.hessian(1, 2) += c * P[0][i] * D1[1][j] * D1[2][k];
            }
        }
    }
    s.hessian(1, 0) = s.hessian(0, 1);
    s.hessian(2, 0) = s.hessian(0, 2);
    s.hessian(2, 1) = s.hessian(1, 2);
    return s;
}

// ---- transforms and sampling ----

// ---- Quadratic patches (Fig. 8) ----

QuadraticPatches::QuadraticPatches(int n, double maxCurvature, double pitch, double core)
    : mN(n), mK(maxCurvature), mPitch(pitch), mCore(core) {
    CF_CHECK(ConfigError, n >= 1 && n <= 64, "patches: n must be in [1, 64], got ", n);
    CF_CHECK(ConfigError, std::isfinite(maxCurvature), "patches: curvature must be finite");
    CF_CHECK(ConfigError, std::isfinite(pitch) && pitch > 0.0,
             "patches: pitch must be positive, got ", pitch);
    CF_CHECK(ConfigError, core > 0.0 && core < 0.5 * pitch,
             "patches: core half-width must be in (0, pitch/2), got ", core);
    const double c = mCore, g = mPitch - 2.0 * mCore;
    // Cubic Hermite slope from (v0, m0) to (v1, m1) over a gutter of width g.
    auto gutter = [g](double x0, double v0, double m0, double v1, double m1) {
        Piece p;
        p.x0 = x0;
        p.d[0] = v0;
        p.d[1] = m0;
        p.d[2] = (3.0 * (v1 - v0) - (2.0 * m0 + m1) * g) / (g * g);
        p.d[3] = (-2.0 * (v1 - v0) + (m0 + m1) * g) / (g * g * g);
        return p;
    };
    std::vector<double> widths;
    const double first = center(0, 0).x();
    mPieces.push_back(gutter(first - c - g, 0.0, 0.0, curvature(0) * c, -curvature(0)));
    widths.push_back(g);
    for (int i = 0; i < n; ++i) {
        const double xi = first + i * mPitch, ki = curvature(i);
        Piece core;  // X' = -k (x - xi) = k c - k s from xi - c
        core.x0 = xi - c;
        core.d[0] = ki * c;
        core.d[1] = -ki;
        mPieces.push_back(core);
        widths.push_back(2.0 * c);
        if (i + 1 < n) {
            const double kn = curvature(i + 1);
            mPieces.push_back(gutter(xi + c, -ki * c, -ki, kn * c, -kn));
        } else {
            mPieces.push_back(gutter(xi + c, -ki * c, -ki, 0.0, 0.0));
        }
        widths.push_back(g);
    }
    Piece flat;
    flat.x0 = mPieces.back().x0 + g;
    mPieces.push_back(flat);
    widths.push_back(0.0);
    for (std::size_t k = 0; k + 1 < mPieces.size(); ++k) {  // integrate X piece by piece
        const Piece& p = mPieces[k];
        const double s = widths[k];
        mPieces[k + 1].h0 = p.h0 + s * (p.d[0] + s * (p.d[1] / 2 + s * (p.d[2] / 3 + s * p.d[3] / 4)));
    }
    // Centre the heights on zero and bound |X'| (dense samples, 1 % margin) for L.
    auto [lo, hi] = heightRange();
    const double shift = 0.25 * (lo + hi);  // heightRange is of X + Y = 2 X
    for (Piece& p : mPieces) p.h0 -= shift;
    double maxSlope = 0.0;
    for (std::size_t k = 0; k + 1 < mPieces.size(); ++k) {
        for (int q = 0; q <= 256; ++q) {
            double v, d1, d2;
            profile(mPieces[k].x0 + widths[k] * q / 256.0, v, d1, d2);
            maxSlope = std::max(maxSlope, std::abs(d1));
        }
    }
    maxSlope *= 1.01;
    mScale = 1.0 / std::sqrt(1.0 + 2.0 * maxSlope * maxSlope);
}

double QuadraticPatches::curvature(int i) const {
    return mN == 1 ? mK : -mK + 2.0 * mK * i / (mN - 1);
}

Eigen::Vector3d QuadraticPatches::center(int i, int j) const {
    const double half = 0.5 * (mN - 1);
    const double x = (i - half) * mPitch, y = (j - half) * mPitch;
    if (mPieces.empty()) return {x, y, 0.0};  // during construction
    double vx, vy, d1, d2;
    profile(x, vx, d1, d2);
    profile(y, vy, d1, d2);
    return {x, y, vx + vy};
}

double QuadraticPatches::halfExtent() const { return 0.5 * (mN + 1) * mPitch - mCore; }

void QuadraticPatches::profile(double x, double& v, double& d1, double& d2) const {
    if (mPieces.empty() || x < mPieces.front().x0) {
        v = mPieces.empty() ? 0.0 : mPieces.front().h0;
        d1 = d2 = 0.0;
        return;
    }
    auto it = std::upper_bound(mPieces.begin(), mPieces.end(), x,
                               [](double a, const Piece& p) { return a < p.x0; });
    const Piece& p = *(it - 1);
    const double s = x - p.x0;
    const double* d = p.d;
    v = p.h0 + s * (d[0] + s * (d[1] / 2 + s * (d[2] / 3 + s * d[3] / 4)));
    d1 = d[0] + s * (d[1] + s * (d[2] + s * d[3]));
    d2 = d[1] + s * (2.0 * d[2] + s * 3.0 * d[3]);
}

std::pair<double, double> QuadraticPatches::heightRange() const {
    double lo = 0.0, hi = 0.0;
    bool first = true;
    const double e = halfExtent();
    for (int q = 0; q <= 8192; ++q) {
        double v, d1, d2;
        profile(-e + 2.0 * e * q / 8192.0, v, d1, d2);
        lo = first ? v : std::min(lo, v);
        hi = first ? v : std::max(hi, v);
        first = false;
    }
    return {2.0 * lo, 2.0 * hi};
}

double QuadraticPatches::value(const Eigen::Vector3d& x) const {
    double vx, vy, d1, d2;
    profile(x[0], vx, d1, d2);
    profile(x[1], vy, d1, d2);
    return mScale * (x[2] - vx - vy);
}

FieldSample QuadraticPatches::eval(const Eigen::Vector3d& x) const {
    double vx, dx1, dx2, vy, dy1, dy2;
    profile(x[0], vx, dx1, dx2);
    profile(x[1], vy, dy1, dy2);
    FieldSample s;
    s.value = mScale * (x[2] - vx - vy);
    s.gradient = mScale * Eigen::Vector3d(-dx1, -dy1, 1.0);
    s.hessian(0, 0) = -mScale * dx2;
    s.hessian(1, 1) = -mScale * dy2;
    return s;
}

openvdb::math::Transform::Ptr makeTransform(const Eigen::Matrix3d& A, const Eigen::Vector3d& t) {
    CF_CHECK(ConfigError, A.allFinite() && t.allFinite() && std::abs(A.determinant()) > 0.0,
             "index-to-world map is singular or not finite");
    openvdb::math::Mat4d m = openvdb::math::Mat4d::identity();  // row-vector: w = i * m
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) m(c, r) = A(r, c);
        m(3, r) = t[r];
    }
    openvdb::math::AffineMap::Ptr affine(new openvdb::math::AffineMap(m));
    return openvdb::math::Transform::Ptr(
        new openvdb::math::Transform(openvdb::math::simplify(affine)));
}

openvdb::math::Transform::Ptr boxTransform(int n, const Eigen::Vector3d& lo,
                                           const Eigen::Vector3d& hi) {
    CF_CHECK(ConfigError, n >= 2, "box needs at least 2 samples per axis, got ", n);
    const Eigen::Vector3d step = (hi - lo) / static_cast<double>(n - 1);
    return makeTransform(step.asDiagonal(), lo);
}

openvdb::FloatGrid::Ptr sampleField(const Field& field, const openvdb::math::Transform& xform,
                                    const openvdb::CoordBBox& bbox, const SampleOptions& options) {
    CF_CHECK(ConfigError, !bbox.empty(), "sampleField: empty index box");
    CF_CHECK(ConfigError, xform.isLinear(), "sampleField: the transform must be affine");
    using LeafT = openvdb::FloatTree::LeafNodeType;
    constexpr int kDim = LeafT::DIM;
    const bool band = options.bandWidth > 0.0;
    const float bg = band ? static_cast<float>(options.bandWidth) : options.background;
    const openvdb::Coord lo = bbox.min(), hi = bbox.max();
    openvdb::Coord leafLo, nLeaves;
    for (int a = 0; a < 3; ++a) {
        leafLo[a] = lo[a] & ~(kDim - 1);
        nLeaves[a] = ((hi[a] & ~(kDim - 1)) - leafLo[a]) / kDim + 1;
    }
    const std::size_t total = static_cast<std::size_t>(nLeaves[0]) * nLeaves[1] * nLeaves[2];
    std::vector<LeafT*> leaves(total, nullptr);
    const openvdb::math::Mat4d m = xform.baseMap()->getAffineMap()->getMat4();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, total),
                      [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t b = r.begin(); b != r.end(); ++b) {
            const int ib = static_cast<int>(b % nLeaves[0]);
            const int jb = static_cast<int>((b / nLeaves[0]) % nLeaves[1]);
            const int kb = static_cast<int>(b / (static_cast<std::size_t>(nLeaves[0]) * nLeaves[1]));
            const openvdb::Coord o = leafLo + openvdb::Coord(ib * kDim, jb * kDim, kb * kDim);
            auto* leaf = new LeafT(o, bg, false);
            bool any = false;
            for (int x = 0; x < kDim; ++x) {
                for (int y = 0; y < kDim; ++y) {
                    for (int z = 0; z < kDim; ++z) {
                        const openvdb::Coord ijk = o + openvdb::Coord(x, y, z);
                        if (!bbox.isInside(ijk)) continue;
                        const openvdb::Vec3d w = m.transform(openvdb::Vec3d(ijk[0], ijk[1], ijk[2]));
                        const double v = field.value(Eigen::Vector3d(w[0], w[1], w[2]));
                        const openvdb::Index off = LeafT::coordToOffset(ijk);
                        if (!band) {
                            leaf->setValueOn(off, static_cast<float>(v));
                            any = true;
                        } else if (std::abs(v) <= options.bandWidth) {
                            leaf->setValueOn(off, static_cast<float>(v));
                            any = true;
                        } else {
                            leaf->setValueOff(off, v > 0 ? bg : -bg);
                        }
                    }
                }
            }
            if (any) {
                leaves[b] = leaf;
            } else {
                delete leaf;
            }
        }
    });
    openvdb::FloatGrid::Ptr grid = openvdb::FloatGrid::create(bg);
    for (LeafT* leaf : leaves) {
        if (leaf) grid->tree().addLeaf(leaf);
    }
    grid->setTransform(xform.copy());
    grid->setName(options.gridName.empty() ? field.name() : options.gridName);
    if (band) {
        openvdb::tools::signedFloodFill(grid->tree());
        grid->setGridClass(openvdb::GRID_LEVEL_SET);
    } else {
        grid->setGridClass(openvdb::GRID_FOG_VOLUME);
    }
    return grid;
}

openvdb::FloatGrid::Ptr sampleFieldOnBox(const Field& field, int n, const Eigen::Vector3d& lo,
                                         const Eigen::Vector3d& hi, const SampleOptions& options) {
    const openvdb::math::Transform::Ptr xform = boxTransform(n, lo, hi);
    return sampleField(field, *xform,
                       openvdb::CoordBBox(openvdb::Coord(0), openvdb::Coord(n - 1)), options);
}

}  // namespace curvflow::curvature
