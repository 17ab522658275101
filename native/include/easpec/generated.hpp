// The nanobind adapter of the steps spec-compile --target cpp writes: a step's inputs and memory
// read from the Python records the scheduler gives it into the step's C++ structs, its step's
// times from the scheduler's step context, its outputs and memory writes handed back as the
// Python step's are. The steps themselves are plain C++ (easpec/step.hpp, easpec/ops.hpp); a C++
// host (easpec/host.hpp) runs them without any of this.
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
#include "easpec/step.hpp"

namespace easpec {
namespace gen {

namespace nb = nanobind;

// ---- records ---------------------------------------------------------------------------------
/// How a generated record struct crosses: the unit specialises it with ``from_python`` (a Python
/// Record, field by field) and ``to_python`` (one Record).
template <class T>
struct record_io {
  static constexpr bool defined = false;
};
template <class T>
constexpr bool is_record = record_io<T>::defined;

// ---- reading the step's records ------------------------------------------------------------
/// A Python value as the C++ type T: none stays none for an optional type.
template <class T>
T cast(nb::handle value) {
  if constexpr (is_optional<T>::value) {
    if (value.is_none()) return std::nullopt;
    return cast<typename T::value_type>(value);
  } else if constexpr (is_record<T>) {
    return record_io<T>::from_python(value);
  } else {
    return nb::cast<T>(value);
  }
}

/// A buffer or memory field of a record (``x.E_x``).
template <class T>
T read(nb::handle record, const char* field) {
  return cast<T>(record.attr(field));
}

/// A field of a Python Record value (``r["F"]``).
template <class T>
T field(nb::handle record, const char* name) {
  return cast<T>(record[name]);
}

// ---- the step's times, from the scheduler's step context (runtime/agent.py:StepContext) -----
/// ctx.now_us: the time of instant i.
inline std::int64_t now_us(nb::handle ctx) { return nb::cast<std::int64_t>(ctx.attr("now_us")); }

/// What the context's times (ctx.times, an InputTimes; None: none) say of input ``slot``; ``at``
/// asks them (value_at) when the step reads x's history.
template <class V>
InputTime<V> input_time(nb::handle ctx, const char* slot, bool history) {
  InputTime<V> t;
  nb::object times = ctx.attr("times");
  if (times.is_none()) return t;
  t.fresh = nb::cast<bool>(times.attr("is_new")(slot));
  nb::object produced = times.attr("produced_us")(slot);
  t.produced_us = produced.is_none() ? -1 : nb::cast<std::int64_t>(produced);
  nb::object origin = times.attr("origin_us")(slot);
  t.origin_us = origin.is_none() ? -1 : nb::cast<std::int64_t>(origin);
  if (history) {
    nb::object value_at = times.attr("value_at");
    t.lookup = [value_at, slot](std::int64_t origin_us) {
      return cast<std::optional<V>>(value_at(slot, origin_us));
    };
  }
  return t;
}

/// The C++ twin of a Python KinematicModel (runtime/ops/kinematics.py), made once per model from
/// its Pinocchio text archive; the Python model is kept alive with it. Shared without ownership:
/// the table keeps it for the process.
inline std::shared_ptr<ops::KinematicModel> model(nb::handle record, const char* field) {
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
  return std::shared_ptr<ops::KinematicModel>(std::shared_ptr<void>(), found->second.native.get());
}

// ---- handing values back ---------------------------------------------------------------------
/// runtime/values.py:Record, the class a record value is.
inline nb::handle record_type() {
  static nb::object type = nb::module_::import_("easpec.runtime.values").attr("Record");  // kept for the process
  return type;
}

template <class T>
nb::object to_python(const T& value) {
  if constexpr (is_record<T>) return record_io<T>::to_python(value);
  else return nb::cast(value);
}
template <class T>
nb::object to_python(const std::optional<T>& value) {
  return value.has_value() ? to_python(*value) : nb::none();
}

}  // namespace gen
}  // namespace easpec
