// The nanobind adapter of the steps spec-compile --target cpp writes: a step's inputs and memory
// read from the Python records the scheduler gives it into the step's C++ structs (NumPy's C
// arrays through the buffer protocol, names as interned strings), its step's times from the
// scheduler's step context, its fallbacks counted there, its outputs and memory writes handed back
// as the Python step's are (new NumPy arrays), and the verdicts of the invariants the monitor asks
// it to check left for the monitor. The steps themselves are plain C++ (easpec/step.hpp,
// easpec/ops.hpp); a C++ host (easpec/host.hpp) runs them without any of this.
#pragma once

#include <cstdint>
#include <cstring>
#include <memory>
#include <optional>
#include <stdexcept>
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

/// An interned Python string made once per place it is written (the names of a step's buffers,
/// memory fields and record fields, looked up at every step: no string made and hashed each time).
#define EASPEC_NAME(text) \
  ([]() -> ::nanobind::handle { static PyObject* const name = PyUnicode_InternFromString(text); return name; }())

// ---- reading the step's records ------------------------------------------------------------
/// A float64 Eigen vector, or matrix stored row by row (what crosses as NumPy's C arrays).
template <class T, class = void>
struct is_plain_dense : std::false_type {};
template <class T>
struct is_plain_dense<T, std::enable_if_t<std::is_base_of_v<Eigen::PlainObjectBase<T>, T>>>
    : std::bool_constant<std::is_same_v<typename T::Scalar, double> && (T::IsVectorAtCompileTime || T::IsRowMajor)> {};

/// numpy.ndarray, the type of the arrays the buffers hold.
inline PyTypeObject* ndarray_type() {
  static PyObject* type = nb::object(nb::module_::import_("numpy").attr("ndarray")).release().ptr();  // kept
  return reinterpret_cast<PyTypeObject*>(type);
}

/// A C-contiguous float64 NumPy array of T's shape read into ``out`` through the buffer protocol;
/// false (nothing read) for anything else, which nanobind's caster then converts (or refuses) as
/// before: the same values, without its DLPack exchange at every read.
template <class T>
bool dense_from_python(nb::handle value, T& out) {
  if (Py_TYPE(value.ptr()) != ndarray_type()) return false;
  Py_buffer view;
  if (PyObject_GetBuffer(value.ptr(), &view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
    PyErr_Clear();
    return false;
  }
  const bool is_double = view.itemsize == 8 && view.format != nullptr &&
                         (std::strcmp(view.format, "d") == 0 || std::strcmp(view.format, "<d") == 0 ||
                          std::strcmp(view.format, "=d") == 0);
  bool ok = false;
  if constexpr (T::IsVectorAtCompileTime) {
    if (is_double && view.ndim == 1) {
      const Py_ssize_t n = view.shape[0];
      ok = T::SizeAtCompileTime == Eigen::Dynamic || n == T::SizeAtCompileTime;
      if (ok) out.resize(static_cast<Eigen::Index>(n));
    }
  } else {
    if (is_double && view.ndim == 2) {
      const Py_ssize_t r = view.shape[0], c = view.shape[1];
      ok = (T::RowsAtCompileTime == Eigen::Dynamic || r == T::RowsAtCompileTime) &&
           (T::ColsAtCompileTime == Eigen::Dynamic || c == T::ColsAtCompileTime);
      if (ok) out.resize(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c));
    }
  }
  if (ok && out.size() > 0) std::memcpy(out.data(), view.buf, static_cast<std::size_t>(out.size()) * sizeof(double));
  PyBuffer_Release(&view);
  return ok;
}

template <class T>
struct is_vector_of_dense : std::false_type {};
template <class T, class A>
struct is_vector_of_dense<std::vector<T, A>> : is_plain_dense<T> {};

template <class T>
T cast(nb::handle value);

/// A Python value as the C++ type T: none stays none for an optional type.
template <class T>
T cast(nb::handle value) {
  if constexpr (is_vector_of_dense<T>::value) {  // a trajectory: a list (or tuple) of arrays, each read as one
    PyObject* seq = value.ptr();
    if (PyList_CheckExact(seq) || PyTuple_CheckExact(seq)) {
      const Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
      PyObject** items = PySequence_Fast_ITEMS(seq);
      T out;
      out.reserve(static_cast<std::size_t>(n));
      for (Py_ssize_t i = 0; i < n; ++i) {
        typename T::value_type item;
        if (!dense_from_python(nb::handle(items[i]), item)) return nb::cast<T>(value);  // (nanobind's, as before)
        out.push_back(std::move(item));
      }
      return out;
    }
    return nb::cast<T>(value);
  } else if constexpr (is_optional<T>::value) {
    if (value.is_none()) return std::nullopt;
    return gen::cast<typename T::value_type>(value);
  } else if constexpr (is_record<T>) {
    return record_io<T>::from_python(value);
  } else if constexpr (is_plain_dense<T>::value) {
    T out;
    if (dense_from_python(value, out)) return out;
    return nb::cast<T>(value);
  } else {
    return nb::cast<T>(value);
  }
}

/// A buffer or memory field of a record (``x.E_x``). (The value is made an object first and cast
/// by gen::cast by name: an attribute accessor would select nanobind's own cast by argument lookup.)
template <class T>
T read(nb::handle record, const char* field) {
  nb::object value = record.attr(field);
  return gen::cast<T>(value);
}
template <class T>
T read(nb::handle record, nb::handle field) {
  nb::object value = record.attr(field);
  return gen::cast<T>(value);
}

/// A field of a Python Record value (``r["F"]``).
template <class T>
T field(nb::handle record, const char* name) {
  nb::object value = record[name];
  return gen::cast<T>(value);
}
template <class T>
T field(nb::handle record, nb::handle name) {
  nb::object value = record[name];
  return gen::cast<T>(value);
}

// ---- the step's times, from the scheduler's step context (runtime/agent.py:StepContext) -----
/// ctx.now_us: the time of instant i.
inline std::int64_t now_us(nb::handle ctx) { return nb::cast<std::int64_t>(ctx.attr(EASPEC_NAME("now_us"))); }

/// What the context's times (ctx.times, an InputTimes; None: none) say of input ``slot`` (a name
/// kept for the process: EASPEC_NAME); ``at`` asks them (value_at) when the step reads x's history.
template <class V>
InputTime<V> input_time(nb::handle ctx, nb::handle slot, bool history) {
  InputTime<V> t;
  nb::object times = ctx.attr(EASPEC_NAME("times"));
  if (times.is_none()) return t;
  t.fresh = nb::cast<bool>(times.attr(EASPEC_NAME("is_new"))(slot));
  nb::object produced = times.attr(EASPEC_NAME("produced_us"))(slot);
  t.produced_us = produced.is_none() ? -1 : nb::cast<std::int64_t>(produced);
  nb::object origin = times.attr(EASPEC_NAME("origin_us"))(slot);
  t.origin_us = origin.is_none() ? -1 : nb::cast<std::int64_t>(origin);
  if (history) {
    nb::object value_at = times.attr(EASPEC_NAME("value_at"));
    t.lookup = [value_at, slot](std::int64_t origin_us) {
      nb::object value = value_at(slot, origin_us);
      return gen::cast<std::optional<V>>(value);
    };
  }
  return t;
}
template <class V>
InputTime<V> input_time(nb::handle ctx, const char* slot, bool history) {
  // (a name made here: kept for the process, as the lookup may outlive the call)
  return input_time<V>(ctx, nb::handle(PyUnicode_InternFromString(slot)), history);
}

/// The C++ twin of a Python KinematicModel (runtime/ops/kinematics.py), made once per model from
/// its Pinocchio text archive; the Python model is kept alive with it. Shared without ownership:
/// the table keeps it for the process.
inline std::shared_ptr<ops::KinematicModel> model(nb::handle record, nb::handle field) {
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
inline std::shared_ptr<ops::KinematicModel> model(nb::handle record, const char* field) {
  nb::str name(field);
  return model(record, name);
}

// ---- handing values back ---------------------------------------------------------------------
/// runtime/values.py:Record, the class a record value is.
inline nb::handle record_type() {
  static nb::object type = nb::module_::import_("easpec.runtime.values").attr("Record");  // kept for the process
  return type;
}

/// A float64 Eigen vector or row-major matrix as a new NumPy array (numpy.empty, filled): the shape,
/// dtype and values nanobind's caster gives ((n,) for a vector, (r, c) for a matrix), without its
/// export machinery (a fifth of the time: a step hands back several arrays).
template <class T>
nb::object dense_to_python(const T& value) {
  static PyObject* empty = nb::object(nb::module_::import_("numpy").attr("empty")).release().ptr();  // kept for the process
  nb::object shape = T::IsVectorAtCompileTime ? nb::make_tuple(static_cast<Py_ssize_t>(value.size()))
                                              : nb::make_tuple(static_cast<Py_ssize_t>(value.rows()),
                                                               static_cast<Py_ssize_t>(value.cols()));
  nb::object array = nb::steal(PyObject_CallOneArg(empty, shape.ptr()));
  if (!array.is_valid()) throw nb::python_error();
  Py_buffer view;
  if (PyObject_GetBuffer(array.ptr(), &view, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) != 0) throw nb::python_error();
  const std::size_t bytes = static_cast<std::size_t>(value.size()) * sizeof(double);
  if (static_cast<std::size_t>(view.len) == bytes && bytes > 0) std::memcpy(view.buf, value.data(), bytes);
  PyBuffer_Release(&view);
  return array;
}

template <class T>
nb::object to_python(const T& value) {
  if constexpr (is_record<T>) return record_io<T>::to_python(value);
  else if constexpr (is_plain_dense<T>::value) return dense_to_python(value);
  else return nb::cast(value);
}
template <class T>
nb::object to_python(const std::optional<T>& value) {
  return value.has_value() ? to_python(*value) : nb::none();
}

// ---- what a step reports besides its values ---------------------------------------------------
/// The ?? fallbacks a step took, counted in its context as the Python step counts them
/// (``ctx.fell_back(site, None)``; a value shared by several lines of a fused step: each line).
inline void count_fallbacks(nb::handle ctx, const std::vector<int>& hit,
                            const std::vector<std::vector<const char*>>& sites) {
  if (hit.empty()) return;
  nb::object fell_back = ctx.attr(EASPEC_NAME("fell_back"));
  for (int i : hit) {
    const auto& group = sites[static_cast<std::size_t>(i)];
    if (group.size() == 1) {
      fell_back(nb::str(group[0]), nb::none());
    } else {
      nb::list lines;
      for (const char* line : group) lines.append(nb::str(line));
      fell_back(nb::tuple(lines), nb::none());
    }
  }
}

/// An invariant evaluated on one step, as the Python monitor's evaluate_all has it: its assumption
/// does not hold (none), what must hold does not or does, or the evaluation raised (a violation).
enum class Verdict : signed char { none, fails, holds, raised };

template <class F>
Verdict evaluate(F&& f) {
  try {
    const std::optional<bool> holds = f();
    if (!holds.has_value()) return Verdict::none;
    return *holds ? Verdict::holds : Verdict::fails;
  } catch (const std::exception&) {
    return Verdict::raised;
  }
}

/// Which invariants a step checks: the mask in ``checks[0]`` (a Python list ``[mask, outputs,
/// verdicts, tally]`` the harness gives; None: none), bit k for the definition's k-th invariant.
inline std::uint64_t checks_of(nb::handle checks) {
  if (checks.is_none()) return 0;
  if (!PyList_CheckExact(checks.ptr()) || PyList_GET_SIZE(checks.ptr()) != 4)
    throw std::invalid_argument("checks: a list [mask, outputs, verdicts, tally] or None");
  return nb::cast<std::uint64_t>(nb::handle(PyList_GET_ITEM(checks.ptr(), 0)));
}

inline void set_item(PyObject* list, Py_ssize_t i, const nb::object& value) {
  PyObject* previous = PyList_GET_ITEM(list, i);
  PyList_SET_ITEM(list, i, value.inc_ref().ptr());
  Py_XDECREF(previous);
}

/// A checked step's verdicts (in the mask's order), reported as ``checks`` asks: with no tally
/// (``checks[3]`` None), the step's outputs dict (which its commit record holds) and the verdicts
/// as a tuple of None/True/False, or None if one raised (the monitor then evaluates them itself);
/// with a tally (a writable buffer of int64, three per invariant: checks, violations, the time in
/// us of the first, -1 before), counted there as the monitor counts (a raised one: a violation),
/// the outputs dict kept to say which step was.
inline void checked(nb::handle checks, const nb::object& outputs, const std::vector<Verdict>& verdicts,
                    nb::handle ctx) {
  PyObject* list = checks.ptr();
  PyObject* tally = PyList_GET_ITEM(list, 3);
  set_item(list, 1, outputs);
  if (tally == Py_None) {
    nb::object found = nb::none();
    bool raised = false;
    for (Verdict v : verdicts) raised = raised || v == Verdict::raised;
    if (!raised) {
      nb::list items;
      for (Verdict v : verdicts) items.append(v == Verdict::none ? nb::none() : nb::object(nb::bool_(v == Verdict::holds)));
      found = nb::tuple(items);
    }
    set_item(list, 2, found);
    return;
  }
  bool violated = false;
  for (Verdict v : verdicts) violated = violated || v == Verdict::fails || v == Verdict::raised;
  const std::int64_t now = violated ? nb::cast<std::int64_t>(ctx.attr(EASPEC_NAME("now_us"))) : -1;
  Py_buffer view;
  if (PyObject_GetBuffer(tally, &view, PyBUF_WRITABLE) != 0) throw nb::python_error();
  if (view.len != static_cast<Py_ssize_t>(verdicts.size() * 3 * sizeof(std::int64_t))) {
    PyBuffer_Release(&view);
    throw std::invalid_argument("checks: a tally of three int64 per invariant checked");
  }
  auto* counts = static_cast<std::int64_t*>(view.buf);
  for (std::size_t k = 0; k < verdicts.size(); ++k) {
    const Verdict v = verdicts[k];
    if (v == Verdict::none) continue;
    ++counts[3 * k];
    if (v == Verdict::holds) continue;
    ++counts[3 * k + 1];
    if (counts[3 * k + 2] < 0) counts[3 * k + 2] = now;
  }
  PyBuffer_Release(&view);
}

}  // namespace gen
}  // namespace easpec
