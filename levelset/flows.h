// SPDX-License-Identifier: Apache-2.0
/// @file levelset/flows.h
/// @brief Internal: constructors of the concrete evolvers behind makeEvolver().
#pragma once

#include <memory>

#include "levelset/evolver.h"

namespace curvflow::levelset::detail {

std::unique_ptr<Evolver> makeMeanCurvatureFlow(openvdb::FloatGrid::Ptr phi,
                                               const EvolverParams& params);
/// @param anisotropic false: conductance 1 ("iso"); true: edge-stopping ("aniso")
std::unique_ptr<Evolver> makeNormalDiffusionFlow(openvdb::FloatGrid::Ptr phi,
                                                 const EvolverParams& params, bool anisotropic);
std::unique_ptr<Evolver> makeFourthOrderFlow(openvdb::FloatGrid::Ptr phi,
                                             const EvolverParams& params);

}  // namespace curvflow::levelset::detail
