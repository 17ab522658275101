// easpec native: a pinocchio::Model from the text archive the Python binding writes
// (pin.Model.saveToString()). Apart from ops.hpp because Boost.Serialization's headers double
// a translation unit's compile time: native/model_io.cpp is compiled (and cached) on its own.
#pragma once

#include <string>

#include <pinocchio/multibody.hpp>

namespace easpec {
namespace ops {

/// The model pin.Model.saveToString() wrote (Boost's text archive: every double in 17 digits,
/// infinities included), read back exactly. Throws std::invalid_argument for a bad archive.
pinocchio::Model model_from_archive(const std::string& text);

/// The model as pin.Model.saveToString() writes it (to check that the two models are equal).
std::string model_to_archive(const pinocchio::Model& model);

}  // namespace ops
}  // namespace easpec
