// SPDX-License-Identifier: Apache-2.0
/// @file levelset/scenes.h
/// @brief Procedural test shapes as narrow-band level sets (with their exact geometry, for
/// error measurement), and conversions of meshes and scalar volumes to level sets.
///
/// Scene spec syntax: `NAME[,key=value...]`, e.g. `csg,voxels=64,noise=0.5,seed=1`.
///   NAME      sphere | torus | csg
///   voxels=N  voxels across the shape's longest side (default 64; N >= 8)
///   noise=A   amplitude of seeded noise along the normal, in voxels (default 0: clean)
///   seed=S    noise seed (default 1; the same seed gives the same grid on any thread count)
///   band=W    narrow-band half-width in voxels (default 3)
/// Shapes, in world units, centred at the origin; dx = (longest side) / voxels:
///   sphere  radius 1 (longest side 2)
///   torus   in the xy plane, ring radius 0.7, tube radius 0.3 (longest side 2)
///   csg     box |x| <= 1, |y| <= 0.55, |z| <= 0.55 united with a cylinder along z of
///           radius 0.4, |z| <= 0.9 (longest side 2): 90-degree convex box edges and cap
///           rims, 90-degree concave rims where the cylinder leaves the box.
/// Noise: phi(x) = d(x) + A dx u(ijk), u uniform in [-1, 1] hashed from (seed, ijk), then
/// renormalised to a signed distance (the surface moves by about +-A voxels along the normal).
#pragma once

#include <openvdb/openvdb.h>

#include <cstdint>
#include <filesystem>
#include <iosfwd>
#include <string>
#include <vector>

namespace curvflow::levelset {

/// @brief A parsed scene spec (see the file comment for the syntax).
struct SceneSpec {
    std::string name = "sphere";
    int voxels = 64;
    double noiseVoxels = 0.0;
    std::uint64_t seed = 1;
    int halfWidthVoxels = 3;

    /// @brief Voxel size in world units.
    double voxelSize() const;
    /// @brief Canonical spec string; parseSceneSpec(toString()) gives the same spec.
    std::string toString() const;
};

/// @brief Parse "NAME[,key=value...]". @throw ConfigError naming the bad part and the
/// accepted keys and names.
SceneSpec parseSceneSpec(const std::string& spec);

/// @brief The scene names, in a stable order.
const std::vector<std::string>& sceneNames();

/// @brief Build the narrow-band signed distance of a scene (GRID_LEVEL_SET, negative inside,
/// background = halfWidth * dx, grid named "surface"). @throw ConfigError
openvdb::FloatGrid::Ptr makeScene(const SceneSpec& spec);
openvdb::FloatGrid::Ptr makeScene(const std::string& spec);

/// @brief Signed distance (world units, negative inside) from `xWorld` to the CLEAN shape
/// of `spec` (noise ignored): the truth that errors are measured against. For csg the value
/// is exact outside and near the surface, a bound deeper inside.
double sceneDistance(const SceneSpec& spec, const openvdb::Vec3d& xWorld);

/// @brief A point on a sharp edge of a scene, and the direction to probe it along.
struct CreaseSample {
    openvdb::Vec3d pointWorld;   ///< on the true edge
    openvdb::Vec3d probeDir;     ///< unit bisector of the two face normals (outward)
    bool convex = true;          ///< convex (ridge) or concave (valley) edge
};

/// @brief Midpoints and other well-separated samples of the sharp edges ("csg"; empty for
/// smooth scenes).
std::vector<CreaseSample> sceneCreases(const SceneSpec& spec);

/// @brief Signed offset (voxels) of the zero crossing of `phi` along the line
/// `c.pointWorld + s c.probeDir` from the true edge point: 0 for a sharp edge, negative when
/// the edge was rounded inward (convex) / filled (concave: positive is outward). Returns NaN
/// only when no crossing lies within +-halfWidth voxels (documented exception to no-NaN:
/// callers test std::isfinite).
double creaseOffsetVoxels(const openvdb::FloatGrid& phi, const CreaseSample& c);

/// @brief RMS and max of |sceneDistance| over the zero crossing of `phi`, in voxels: how far
/// the surface is from the clean shape. Interface voxels are projected onto phi = 0 first.
struct ShapeError {
    double rmsVoxels = 0.0;
    double maxVoxels = 0.0;
    std::size_t samples = 0;
};
ShapeError shapeError(const openvdb::FloatGrid& phi, const SceneSpec& truth);

/// @brief The zero crossing of `phi` as points: every interface voxel (|phi| < dx) projected
/// onto phi = 0 along its central-difference gradient (voxels with a zero or non-finite
/// gradient are left out). What shapeError measures; the studies measure radii with it.
std::vector<openvdb::Vec3d> zeroCrossingPoints(const openvdb::FloatGrid& phi);

/// @brief A polygon mesh as read from a file, fanned into triangles (world coordinates).
struct TriangleMesh {
    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec3I> triangles;
};

/// @brief Parse a mesh from a stream: `format` is "obj", "ply" (ascii or
/// binary_little_endian) or "off"; `name` is used in messages. Every vertex must be finite,
/// every face index in range, and there must be at least one face.
/// @throw IoError naming `name` and the problem (never anything else for any input bytes)
TriangleMesh readMesh(std::istream& in, const std::string& format, const std::string& name);

/// @brief Load a triangle/polygon mesh (OBJ, PLY ascii or binary, OFF) and convert it to a
/// level set with `voxelsAcross` voxels along its bounding box's longest side
/// (openvdb::tools::meshToLevelSet; faces with more than 4 corners are fanned).
/// @throw IoError for a missing or malformed file; ConfigError for voxelsAcross < 8
openvdb::FloatGrid::Ptr meshToLevelSet(const std::filesystem::path& path, int voxelsAcross,
                                       int halfWidthVoxels = 3);

/// @brief Turn the isosurface `iso` of a scalar volume into a level set (same transform).
/// `insideHigher`: true when the inside of objects has values above `iso` (CT convention).
/// The crossing is located by linear interpolation and the band rebuilt as a signed distance.
/// @throw ConfigError when no voxel crosses `iso`
openvdb::FloatGrid::Ptr volumeToLevelSet(const openvdb::FloatGrid& volume, double iso,
                                         bool insideHigher, int halfWidthVoxels = 3);

}  // namespace curvflow::levelset
