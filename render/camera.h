// SPDX-License-Identifier: Apache-2.0
/// @file render/camera.h
/// @brief Pinhole (vertical field of view) and orthographic cameras set by look-at.
///
/// Camera space: x right, y up, the camera looks along -z (OpenGL's convention). Raster
/// space: pixel (0, 0) is the top-left pixel, pixel centres are at +0.5. `worldFromCamera`
/// maps camera-space points to world space.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <string>

#include "render/ray.h"

namespace curvflow::render {

enum class Projection { Perspective, Orthographic };

class Camera {
public:
    Camera() = default;

    /// @brief Perspective camera at `eye` looking at `target`.
    /// @param up a pseudo-up vector (world), not parallel to target - eye
    /// @param fovYDegrees the vertical field of view, in (0, 180) degrees
    /// @param resolution image width and height in pixels (>= 1)
    /// @throw ConfigError for a degenerate frame, a bad angle or an empty image
    static Camera perspective(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                              const Eigen::Vector3d& up, double fovYDegrees,
                              const Eigen::Vector2i& resolution);
    /// @brief Orthographic camera: parallel rays along target - eye; the image spans
    /// `widthWorld` world units horizontally (height follows the aspect ratio). Rays start
    /// on the plane through `eye`.
    /// @throw ConfigError
    static Camera orthographic(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                               const Eigen::Vector3d& up, double widthWorld,
                               const Eigen::Vector2i& resolution);

    /// @brief The world-space ray through raster point `pRaster` (pixel centres at +0.5),
    /// unit direction, t measured in world units from the eye (or the image plane for
    /// orthographic cameras).
    Ray generateRay(const Eigen::Vector2d& pRaster) const;
    /// @brief The ray through the centre of pixel (x, y).
    Ray pixelRay(int x, int y) const { return generateRay(Eigen::Vector2d(x + 0.5, y + 0.5)); }

    const Eigen::Isometry3d& worldFromCamera() const { return mWorldFromCamera; }
    Eigen::Vector3d eye() const { return mWorldFromCamera.translation(); }
    /// @brief Unit view direction (world), from the eye towards the target.
    Eigen::Vector3d forward() const { return -mWorldFromCamera.linear().col(2); }
    Projection projection() const { return mProjection; }
    const Eigen::Vector2i& resolution() const { return mResolution; }
    int width() const { return mResolution.x(); }
    int height() const { return mResolution.y(); }
    double fovYDegrees() const { return mFovYDegrees; }
    double orthoWidthWorld() const { return mOrthoWidth; }
    /// @brief The same view at another image size (same field of view / ortho width).
    /// @throw ConfigError for an empty size
    Camera resized(const Eigen::Vector2i& resolution) const;
    /// @brief One line for metadata: "perspective eye=... target=... up=... fovy=... size=WxH".
    std::string describe() const;

private:
    static Camera frame(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                        const Eigen::Vector3d& up, const Eigen::Vector2i& resolution);
    Eigen::Isometry3d mWorldFromCamera = Eigen::Isometry3d::Identity();
    Eigen::Vector3d mTarget = Eigen::Vector3d::Zero(), mUp = Eigen::Vector3d::UnitY();
    Projection mProjection = Projection::Perspective;
    Eigen::Vector2i mResolution{1, 1};
    double mFovYDegrees = 0.0, mOrthoWidth = 0.0;
    double mHalfWidth = 0.0, mHalfHeight = 0.0;  // image-plane half extents at distance 1
};

}  // namespace curvflow::render
