// SPDX-License-Identifier: Apache-2.0
#include "experiments/common/voxel_nrrd.h"

#include <cmath>
#include <vector>

#include "curvature/util/error.h"
#include "curvature/volume_io.h"

namespace fs = std::filesystem;

namespace curvflow::experiments {

openvdb::CoordBBox itkBox(const openvdb::FloatGrid& grid) {
    openvdb::CoordBBox box = grid.evalActiveVoxelBoundingBox();
    box.expand(kItkPadVoxels);
    return box;
}

void writeVoxelNrrd(const fs::path& path, const openvdb::FloatGrid& grid,
                    const openvdb::CoordBBox& box) {
    const double dx = grid.voxelSize()[0];
    const openvdb::Coord n = box.dim();
    std::vector<double> v;
    v.reserve(std::size_t(n.x()) * n.y() * n.z());
    auto acc = grid.getConstAccessor();
    for (int k = 0; k < n.z(); ++k)
        for (int j = 0; j < n.y(); ++j)
            for (int i = 0; i < n.x(); ++i)
                v.push_back(acc.getValue(box.min() + openvdb::Coord(i, j, k)) / dx);
    curvature::NrrdWriteOptions w;
    w.comments.push_back("curvflow bench smooth: signed distance in voxels, negative inside");
    curvature::writeNrrdArray(path, v,
                              {std::size_t(n.x()), std::size_t(n.y()), std::size_t(n.z())}, w);
}

openvdb::FloatGrid::Ptr readVoxelNrrd(const fs::path& path, const openvdb::FloatGrid& like,
                                      const openvdb::CoordBBox& box) {
    const curvature::NrrdArray a = curvature::readNrrdArray(path);
    const openvdb::Coord n = box.dim();
    CF_CHECK(IoError,
             a.header.sizes.size() == 3 && a.header.sizes[0] == std::size_t(n.x()) &&
                 a.header.sizes[1] == std::size_t(n.y()) && a.header.sizes[2] == std::size_t(n.z()),
             path.string(), ": ITK's output does not have the input's sizes");
    const double dx = like.voxelSize()[0];
    auto g = openvdb::FloatGrid::create(float(4.0 * dx));
    g->setTransform(like.transform().copy());
    g->setGridClass(openvdb::GRID_LEVEL_SET);
    auto acc = g->getAccessor();
    std::size_t idx = 0;
    for (int k = 0; k < n.z(); ++k)
        for (int j = 0; j < n.y(); ++j)
            for (int i = 0; i < n.x(); ++i, ++idx) {
                const double v = a.data[idx];
                CF_CHECK(IoError, std::isfinite(v), path.string(), ": NaN/Inf in ITK's output");
                if (std::abs(v) < 4.0) {
                    acc.setValue(box.min() + openvdb::Coord(i, j, k), float(v * dx));
                }
            }
    return g;
}

}  // namespace curvflow::experiments
