// SPDX-License-Identifier: Apache-2.0
#include "render/camera.h"

#include <cmath>
#include <sstream>

#include "curvature/util/error.h"

namespace curvflow::render {

namespace {
std::string vec(const Eigen::Vector3d& v) {
    std::ostringstream os;
    os.precision(17);
    os << v.x() << "," << v.y() << "," << v.z();
    return os.str();
}
}  // namespace

Camera Camera::frame(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                     const Eigen::Vector3d& up, const Eigen::Vector2i& resolution) {
    CF_CHECK(ConfigError, resolution.x() >= 1 && resolution.y() >= 1,
             "image size must be at least 1x1, got ", resolution.x(), "x", resolution.y());
    CF_CHECK(ConfigError, eye.allFinite() && target.allFinite() && up.allFinite(),
             "camera eye, target and up must be finite");
    const Eigen::Vector3d toTarget = target - eye;
    CF_CHECK(ConfigError, toTarget.norm() > 0.0, "camera eye and target coincide at (", vec(eye),
             ")");
    const Eigen::Vector3d w = -toTarget.normalized();  // camera +z points back at the eye
    Eigen::Vector3d u = up.cross(w);
    CF_CHECK(ConfigError, u.norm() > 1e-9 * up.norm() && up.norm() > 0.0, "camera up (", vec(up),
             ") is zero or parallel to the view direction [hint: pass --up with another axis]");
    u.normalize();
    const Eigen::Vector3d v = w.cross(u);
    Camera c;
    c.mWorldFromCamera.linear().col(0) = u;
    c.mWorldFromCamera.linear().col(1) = v;
    c.mWorldFromCamera.linear().col(2) = w;
    c.mWorldFromCamera.translation() = eye;
    c.mTarget = target;
    c.mUp = up;
    c.mResolution = resolution;
    return c;
}

Camera Camera::perspective(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                           const Eigen::Vector3d& up, double fovYDegrees,
                           const Eigen::Vector2i& resolution) {
    CF_CHECK(ConfigError, fovYDegrees > 0.0 && fovYDegrees < 180.0,
             "vertical field of view must be in (0, 180) degrees, got ", fovYDegrees);
    Camera c = frame(eye, target, up, resolution);
    c.mProjection = Projection::Perspective;
    c.mFovYDegrees = fovYDegrees;
    c.mHalfHeight = std::tan(0.5 * fovYDegrees * M_PI / 180.0);
    c.mHalfWidth = c.mHalfHeight * resolution.x() / resolution.y();
    return c;
}

Camera Camera::orthographic(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                            const Eigen::Vector3d& up, double widthWorld,
                            const Eigen::Vector2i& resolution) {
    CF_CHECK(ConfigError, widthWorld > 0.0 && std::isfinite(widthWorld),
             "orthographic width must be positive (world units), got ", widthWorld);
    Camera c = frame(eye, target, up, resolution);
    c.mProjection = Projection::Orthographic;
    c.mOrthoWidth = widthWorld;
    c.mHalfWidth = 0.5 * widthWorld;
    c.mHalfHeight = c.mHalfWidth * resolution.y() / resolution.x();
    return c;
}

Ray Camera::generateRay(const Eigen::Vector2d& pRaster) const {
    // Raster -> screen in [-1, 1]^2, y up.
    const double sx = 2.0 * pRaster.x() / mResolution.x() - 1.0;
    const double sy = 1.0 - 2.0 * pRaster.y() / mResolution.y();
    Ray r;
    if (mProjection == Projection::Perspective) {
        const Eigen::Vector3d dCamera(sx * mHalfWidth, sy * mHalfHeight, -1.0);
        r.origin = mWorldFromCamera.translation();
        r.dir = (mWorldFromCamera.linear() * dCamera).normalized();
    } else {
        r.origin = mWorldFromCamera * Eigen::Vector3d(sx * mHalfWidth, sy * mHalfHeight, 0.0);
        r.dir = forward();
    }
    return r;
}

Camera Camera::resized(const Eigen::Vector2i& resolution) const {
    const Eigen::Vector3d eye = this->eye();
    const Eigen::Vector3d target = eye + forward() * (mTarget - eye).norm();
    return mProjection == Projection::Perspective
               ? perspective(eye, target, mUp, mFovYDegrees, resolution)
               : orthographic(eye, target, mUp, mOrthoWidth, resolution);
}

std::string Camera::describe() const {
    std::ostringstream os;
    os.precision(17);
    os << (mProjection == Projection::Perspective ? "perspective" : "orthographic")
       << " eye=" << vec(eye()) << " target=" << vec(mTarget) << " up=" << vec(mUp);
    if (mProjection == Projection::Perspective) {
        os << " fovy-degrees=" << mFovYDegrees;
    } else {
        os << " ortho-width=" << mOrthoWidth;
    }
    os << " size=" << mResolution.x() << "x" << mResolution.y();
    return os.str();
}

}  // namespace curvflow::render
