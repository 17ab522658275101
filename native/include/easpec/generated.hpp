// What the C++ that spec-compile --target cpp writes is written in: reading a step's inputs and
// memory from the Python records the scheduler gives it, the language's optional values (a lifted
// call is none when an argument is none), its ?? fallbacks (counted per spec line, by the Python
// side, as the Python target counts them), its arithmetic with NumPy's meaning, and the values
// handed back. The operations themselves are easpec/ops.hpp's twins of the Python ones.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <unordered_map>
#include <utility>
#include <vector>

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "easpec/model_io.hpp"
#include "easpec/ops.hpp"

namespace easpec {
namespace gen {

namespace nb = nanobind;
using ops::Pose;
using ops::Vec3;
using ops::VecX;

// ---- optional values ---------------------------------------------------------------------
template <class T>
struct optional_of {
  using type = std::optional<T>;
};
template <class T>
struct optional_of<std::optional<T>> {
  using type = std::optional<T>;
};

/// ``None if a is None or ... else f()``: f's value (itself optional or not) when ``ready``.
template <class F>
auto when(bool ready, F&& f) -> typename optional_of<std::decay_t<decltype(f())>>::type {
  if (!ready) return std::nullopt;
  return f();
}

/// The ?? sites that fell back in one step, by their index in the module's SITES table.
struct Fallbacks {
  std::vector<int> hit;
  void operator()(int site) { hit.push_back(site); }
};

// ---- arithmetic with NumPy's meaning (element-wise on vectors) -------------------------------
template <class A>
constexpr bool is_dense = std::is_base_of_v<Eigen::DenseBase<A>, A>;

template <class A, class B>
auto add(const A& a, const B& b) {
  if constexpr (is_dense<A> && is_dense<B>) return (a.array() + b.array()).matrix().eval();
  else if constexpr (is_dense<A>) return (a.array() + b).matrix().eval();
  else if constexpr (is_dense<B>) return (a + b.array()).matrix().eval();
  else return a + b;
}
template <class A, class B>
auto sub(const A& a, const B& b) {
  if constexpr (is_dense<A> && is_dense<B>) return (a.array() - b.array()).matrix().eval();
  else if constexpr (is_dense<A>) return (a.array() - b).matrix().eval();
  else if constexpr (is_dense<B>) return (a - b.array()).matrix().eval();
  else return a - b;
}
template <class A, class B>
auto mul(const A& a, const B& b) {
  if constexpr (is_dense<A> && is_dense<B>) return (a.array() * b.array()).matrix().eval();
  else if constexpr (is_dense<A>) return (a.array() * b).matrix().eval();
  else if constexpr (is_dense<B>) return (a * b.array()).matrix().eval();
  else return a * b;
}
template <class A, class B>
auto div(const A& a, const B& b) {
  if constexpr (is_dense<A> || is_dense<B>) return (a.array() / b.array()).matrix().eval();
  else return ops::py::div(static_cast<double>(a), static_cast<double>(b));  // Python's ZeroDivisionError
}

// ---- reading the step's records ------------------------------------------------------------
template <class T>
struct is_optional : std::false_type {};
template <class T>
struct is_optional<std::optional<T>> : std::true_type {};

/// A buffer or memory field of a record (``x.E_x``): none stays none for an optional type.
template <class T>
T read(nb::handle record, const char* field) {
  nb::object value = record.attr(field);
  if constexpr (is_optional<T>::value) {
    if (value.is_none()) return std::nullopt;
    return nb::cast<typename T::value_type>(value);
  } else {
    return nb::cast<T>(value);
  }
}

/// The C++ twin of a Python KinematicModel (runtime/ops/kinematics.py), made once per model from
/// its Pinocchio text archive; the Python model is kept alive with it.
inline ops::KinematicModel& model(nb::handle record, const char* field) {
  struct Kept {
    nb::object python;
    std::unique_ptr<ops::KinematicModel> native;
  };
  // never destroyed: its Python references must not be released after the interpreter has ended
  static auto& models = *new std::unordered_map<PyObject*, Kept>();
  nb::object py = record.attr(field);
  auto found = models.find(py.ptr());
  if (found == models.end()) {
    std::string archive = nb::cast<std::string>(py.attr("model").attr("saveToString")());
    std::string frame = nb::cast<std::string>(py.attr("frame"));
    auto native = std::make_unique<ops::KinematicModel>(ops::model_from_archive(archive), frame);
    found = models.emplace(py.ptr(), Kept{py, std::move(native)}).first;
  }
  return *found->second.native;
}

// ---- handing values back ---------------------------------------------------------------------
template <class T>
nb::object to_python(const T& value) {
  return nb::cast(value);
}
template <class T>
nb::object to_python(const std::optional<T>& value) {
  return value.has_value() ? nb::cast(*value) : nb::none();
}

}  // namespace gen
}  // namespace easpec
