// easpec native: the C++ operations (include/easpec/ops.hpp) as a Python module on numpy arrays,
// for the tests that check them against their Python twins and for code that calls them from
// Python. Built and loaded by native/build.py and native/__init__.py.
#include <cstdint>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include "easpec/model_io.hpp"
#include "easpec/ops.hpp"

namespace nb = nanobind;
namespace ops = easpec::ops;
using namespace nb::literals;

namespace {

template <typename F>
F as_function(std::uintptr_t address) {
  return reinterpret_cast<F>(address);
}

void set_blas(std::uintptr_t dgemm, std::uintptr_t dgemv, std::uintptr_t dsyrk, std::uintptr_t ddot,
              std::uintptr_t dgesv) {
  auto& r = ops::blas::routines();
  r.dgemm = as_function<decltype(r.dgemm)>(dgemm);
  r.dgemv = as_function<decltype(r.dgemv)>(dgemv);
  r.dsyrk = as_function<decltype(r.dsyrk)>(dsyrk);
  r.ddot = as_function<decltype(r.ddot)>(ddot);
  r.dgesv = as_function<decltype(r.dgesv)>(dgesv);
}

bool finite_array(nb::ndarray<const double, nb::c_contig, nb::device::cpu> v) {
  return ops::finite(v.data(), v.size());
}

}  // namespace

NB_MODULE(_easpec_native, m) {
  m.doc() = "easpec's C++ operations (native/include/easpec/ops.hpp), each the twin of a Python op";
  ops::py::python_minor() = PY_MINOR_VERSION;  // math.hypot as this interpreter computes it

  nb::exception<ops::ZeroDivisionError>(m, "ZeroDivisionError", PyExc_ZeroDivisionError);
  nb::object linalg_error = nb::module_::import_("numpy.linalg").attr("LinAlgError");
  nb::exception<ops::LinAlgError>(m, "LinAlgError", linalg_error.ptr());

  // ---- the BLAS / LAPACK routines numpy and scipy call (native/linalg.py finds them)
  m.def("set_blas", &set_blas, "dgemm"_a, "dgemv"_a, "dsyrk"_a, "ddot"_a, "dgesv"_a,
        "Use these routines (addresses of ILP64 cblas_dgemm, cblas_dgemv, cblas_dsyrk, cblas_ddot and "
        "LP64 Fortran dgesv) for the products and the solve: the twins' own, for bit-identity.");
  m.def("reset_blas", [] { ops::blas::routines() = ops::blas::Routines(); },
        "Back to the plain loops and Eigen's LU (what a C++ host without BLAS gets).");
  m.def("set_lapack64", [](std::uintptr_t dgesv64) {
    ops::blas::routines().dgesv64 = as_function<decltype(ops::blas::routines().dgesv64)>(dgesv64);
  }, "dgesv64"_a, "numpy.linalg's dgesv (ILP64 Fortran, scipy_dgesv_64_) for np.linalg.solve's twin (0: none).");
  m.def("blas_backend", [] { return std::string(ops::blas::routines().complete() ? "blas" : "plain"); });

  // ---- runtime/ops/kinematics.py
  nb::class_<ops::KinematicModel>(m, "KinematicModel",
                                  "A pinocchio::Model (from pin.Model.saveToString()) with its data, "
                                  "end-effector frame and joint limits.")
      .def(
          "__init__",
          [](ops::KinematicModel* self, const std::string& archive, const std::string& frame) {
            new (self) ops::KinematicModel(ops::model_from_archive(archive), frame);
          },
          "archive"_a, "frame"_a)
      .def_prop_ro("nq", [](const ops::KinematicModel& k) { return k.nq; })
      .def_prop_ro("frame_id", [](const ops::KinematicModel& k) { return static_cast<std::int64_t>(k.frame_id); })
      .def_prop_ro("lower", [](const ops::KinematicModel& k) { return ops::VecX(k.lower); })
      .def_prop_ro("upper", [](const ops::KinematicModel& k) { return ops::VecX(k.upper); })
      .def("archive", [](const ops::KinematicModel& k) { return ops::model_to_archive(k.model); },
           "The model as pin.Model.saveToString() writes it.");

  m.def("motors_to_joints", &ops::motors_to_joints, "m"_a, "gear"_a, "offset"_a);
  m.def("joints_to_motors", &ops::joints_to_motors, "theta"_a, "gear"_a, "offset"_a);
  m.def("forward_kinematics", &ops::forward_kinematics, "model"_a, "theta"_a);
  m.def("inverse_kinematics", &ops::inverse_kinematics, "model"_a, "target"_a, "theta_p"_a);
  m.def(
      "rigid",
      [](const ops::Pose& T) -> std::optional<std::tuple<ops::Rot, ops::Vec3>> {
        auto r = ops::rigid(T);
        if (!r) return std::nullopt;
        return std::make_tuple(ops::Rot(r->first), r->second);
      },
      "T"_a);

  // ---- runtime/ops/motion.py
  m.def("realisable_increment", &ops::realisable_increment, "delta"_a.none(), "gain"_a, "previous"_a, "dt"_a,
        "v_max"_a, "w_max"_a, "a_max"_a, "eps_max"_a);
  m.def("limit_to_workspace", &ops::limit_to_workspace, "increment"_a, "pose_c"_a, "box_min"_a, "box_max"_a,
        "approach_axis"_a, "cone_half_angle"_a);
  m.def("admissible_joints", &ops::admissible_joints, "model"_a, "theta"_a.none());
  m.def("tracking_increment", &ops::tracking_increment, "delta"_a.none(), "velocity"_a.none(), "gain"_a,
        "previous"_a, "dt"_a, "v_max"_a, "w_max"_a, "a_max"_a, "eps_max"_a);
  m.def("lead", &ops::lead, "increment"_a, "pose_c"_a, "velocity"_a, "time"_a);

  // ---- runtime/ops/estimation.py
  m.def("tracked_position", &ops::tracked_position, "p"_a.none(), "v"_a, "a"_a, "z"_a.none(), "new"_a, "since"_a,
        "dt"_a, "latency"_a, "alpha"_a, "beta"_a, "gamma"_a, "coast"_a);
  m.def("tracked_velocity", &ops::tracked_velocity, "p"_a.none(), "v"_a, "a"_a, "z"_a.none(), "new"_a, "since"_a,
        "dt"_a, "latency"_a, "alpha"_a, "beta"_a, "gamma"_a, "coast"_a);
  m.def("tracked_acceleration", &ops::tracked_acceleration, "p"_a.none(), "v"_a, "a"_a, "z"_a.none(), "new"_a,
        "since"_a, "dt"_a, "latency"_a, "alpha"_a, "beta"_a, "gamma"_a, "coast"_a);
  m.def(
      "tracked",
      [](const std::optional<ops::Vec3>& p, const ops::Vec3& v, const ops::Vec3& a, const std::optional<ops::Vec3>& z,
         bool is_new, double since, double dt, double latency, double alpha, double beta, double gamma, double coast) {
        ops::Tracked r = ops::tracked(p, v, a, z, is_new, since, dt, latency, alpha, beta, gamma, coast);
        return std::make_tuple(r.position, r.velocity, r.acceleration);
      },
      "p"_a.none(), "v"_a, "a"_a, "z"_a.none(), "new"_a, "since"_a, "dt"_a, "latency"_a, "alpha"_a, "beta"_a,
      "gamma"_a, "coast"_a, "(position, velocity, acceleration): the fields of estimation.tracked's record.");
  m.def("plane_scale", &ops::plane_scale, "p"_a.none(), "camera"_a.none(), "height"_a);
  m.def("averaged", &ops::averaged, "mean"_a, "sample"_a.none(), "new"_a, "weight"_a);
  m.def("rescaled", &ops::rescaled, "p"_a, "s"_a);

  // ---- runtime/ops/vision.py (the arithmetic on features: no image)
  m.def("no_plane", &ops::no_plane);
  m.def(
      "select_ball_near",
      [](const ops::Features& F, const ops::Mat3R& K, const std::optional<ops::Vec3>& prediction, bool is_new,
         double gate) { return ops::select_ball_near(F, K, prediction, is_new, gate); },
      "F"_a, "K"_a, "prediction"_a.none(), "new"_a, "gate"_a);
  m.def("ball_position", &ops::ball_position, "feature"_a, "K"_a, "radius"_a, "plane"_a);

  // ---- runtime/ops/scalar.py
  m.def("cos", &ops::cos, "x"_a);
  m.def("sin", &ops::sin, "x"_a);
  m.def("component", &ops::component, "v"_a, "k"_a);

  // ---- runtime/ops/conditions.py, runtime/ops/geometry.py
  m.def("held_for", &ops::held_for, "condition"_a, "held_s"_a, "dt"_a);
  m.def("finite", &finite_array, "v"_a);
  m.def("within_joint_limits", &ops::within_joint_limits, "model"_a, "theta"_a);
  m.def("finite_transform", &ops::finite_transform, "t"_a);
  m.def("in_front", &ops::in_front, "p"_a);
  m.def("length", &ops::length, "trajectory"_a);
  m.def("translation_norm", &ops::translation_norm, "t"_a);
  m.def("rotation_norm", &ops::rotation_norm, "t"_a);
  m.def("aligned", &ops::aligned, "p"_a);
  m.def("waypoint", [](const std::vector<ops::Pose>& t, std::int64_t k) { return ops::Pose(ops::waypoint(t, k)); },
        "trajectory"_a, "k"_a);
  m.def("next_waypoint", &ops::next_waypoint, "trajectory"_a, "k"_a, "pose_c"_a, "tolerance"_a);
  m.def(
      "moving_point",
      [](const ops::Vec3& p, const ops::Vec3& v) {
        ops::MovingPoint r = ops::moving_point(p, v);
        return std::make_tuple(r.position, r.velocity);
      },
      "position"_a, "velocity"_a);

  // ---- runtime/primitives.py
  m.def("compose", &ops::compose, "a"_a, "b"_a);
  m.def("inverse", &ops::inverse, "t"_a);
  m.def("transform_point", &ops::transform_point, "t"_a, "p"_a);
  m.def("rotate", &ops::rotate, "t"_a, "v"_a);

  // ---- runtime/se3.py
  m.def(
      "log3_floats",
      [](double r00, double r01, double r02, double r10, double r11, double r12, double r20, double r21,
         double r22) {
        ops::Vec3 w = ops::log3_floats(r00, r01, r02, r10, r11, r12, r20, r21, r22);
        return std::make_tuple(w[0], w[1], w[2]);
      });
  m.def("exp3_floats", &ops::exp3_floats, "x"_a, "y"_a, "z"_a);
  m.def("se3_inverse", &ops::se3_inverse, "T"_a);
  m.def("rotation_angle", &ops::rotation_angle, "R"_a);
  m.def("project_rotation_svd", &ops::project_rotation_svd, "R"_a);
  m.def(
      "align", [](const ops::Vec3& a, const ops::Vec3& b) { return ops::align(a.data(), 1, b); }, "a"_a, "b"_a);
  m.def("hypot", static_cast<double (*)(double, double, double)>(&ops::py::hypot), "x"_a, "y"_a, "z"_a,
        "math.hypot(x, y, z) as CPython computes it.");
  m.def("hypot2", static_cast<double (*)(double, double)>(&ops::py::hypot), "x"_a, "y"_a,
        "math.hypot(x, y) as CPython computes it.");
}
