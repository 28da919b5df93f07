// Loading the robot from its MJCF: a translation unit of its own (the parser is the heaviest header).
#pragma once

#include <pinocchio/multibody/model.hpp>

#include <string>

namespace atlas_core {

// The free-flyer model of the MJCF, as the Python side builds it.
pinocchio::Model load_mjcf_model(const std::string& mjcf_path);

}  // namespace atlas_core
