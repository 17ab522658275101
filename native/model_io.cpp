// easpec native: the kinematic model crosses from Python to C++ as Pinocchio's own text archive
// (runtime/ops/kinematics.py builds it; pin.Model.saveToString() writes it).
#include "easpec/model_io.hpp"

#include <exception>
#include <stdexcept>

#include <pinocchio/serialization.hpp>

namespace easpec {
namespace ops {

pinocchio::Model model_from_archive(const std::string& text) {
  pinocchio::Model model;
  try {
    model.loadFromString(text);
  } catch (const std::exception& exc) {
    throw std::invalid_argument(std::string("not a Pinocchio model archive: ") + exc.what());
  }
  return model;
}

std::string model_to_archive(const pinocchio::Model& model) { return model.saveToString(); }

}  // namespace ops
}  // namespace easpec
