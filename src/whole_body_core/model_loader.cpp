#include "model_loader.hpp"

#include <pinocchio/multibody/joint/joint-free-flyer.hpp>
#include <pinocchio/parsers/mjcf.hpp>

namespace atlas_core {

pinocchio::Model load_mjcf_model(const std::string& mjcf_path) {
  pinocchio::Model model;
  pinocchio::mjcf::buildModel(mjcf_path, pinocchio::JointModelFreeFlyer(), model);
  return model;
}

}  // namespace atlas_core
