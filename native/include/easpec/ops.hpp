// easpec native operations: the C++ twins of the Python operations a generated control step calls
// (runtime/ops/*.py, runtime/se3.py, runtime/primitives.py). Header-only, C++17, on Eigen and
// Pinocchio's C++ API.
//
// Each op is the same algorithm as its twin, written as the same sequence of IEEE operations, so
// that it gives the same bits (docs/native.md says which do and why the others agree to 1e-12):
//  * Python floats: + - * / in the Python order, compiled with -ffp-contract=off (no fused
//    multiply-add the Python side does not do); math.sin/cos/atan2/pow called in the C library, as
//    CPython does (through a pointer, so that the compiler neither folds pow(x, 2) into x * x nor
//    merges sin and cos into sincos); math.hypot is CPython's own vector_norm, ported; Python's
//    errors (ZeroDivisionError, math domain error, OverflowError) are thrown where Python raises.
//  * NumPy products (a @ b, np.dot, np.linalg.norm) go to numpy's BLAS: blas::routines() holds
//    the CBLAS routines numpy calls and the LAPACK dgesv scipy.linalg.lapack calls; the Python
//    loader sets them (native/linalg.py), and every call below passes the order, transpose flags,
//    leading dimensions and strides numpy passes for the twin's arrays. Without them (a C++ host)
//    the products are plain loops (numpy's own loop without BLAS) and the solve is Eigen's
//    partial-pivot LU: then results agree to about 1e-15, not bit for bit.
//  * Pinocchio: the same functions the Python bindings call (forwardKinematics,
//    computeJointJacobians, getFrameJacobian, log6, Jlog6, log3, exp3).
#pragma once

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/LU>
#include <Eigen/SVD>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>

namespace easpec {
namespace ops {

// ------------------------------------------------------------------------------------------ types
/// T[A <- B]: a homogeneous transformation, row-major as the twins' float64 (4, 4) arrays.
using Pose = Eigen::Matrix<double, 4, 4, Eigen::RowMajor>;
using Rot = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
using Vec3 = Eigen::Vector3d;
using VecX = Eigen::VectorXd;
using Mat6xR = Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>;  // numpy's (6, n) C array
using Mat6R = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;

/// Python's ZeroDivisionError (float division by zero).
struct ZeroDivisionError : std::runtime_error {
  using std::runtime_error::runtime_error;
};
/// numpy.linalg.LinAlgError (a singular system).
struct LinAlgError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// ------------------------------------------------------------------- Python's float arithmetic
namespace py {

/// The C library's function, called as CPython calls it (never folded or fused by the compiler).
inline double libm(double (*volatile f)(double), double x) { return f(x); }
inline double libm2(double (*volatile f)(double, double), double x, double y) { return f(x, y); }

/// a / b as Python computes it: ZeroDivisionError for b == 0.
inline double div(double a, double b) {
  if (b == 0.0) throw ZeroDivisionError("float division by zero");
  return a / b;
}

/// math.sqrt: ValueError ("math domain error") below zero.
inline double sqrt(double x) {
  if (x < 0.0) throw std::domain_error("math domain error");
  return std::sqrt(x);  // correctly rounded, as the C library's
}

/// math.sin and math.cos: ValueError for an infinity.
inline double sin(double x) {
  if (std::isinf(x)) throw std::domain_error("math domain error");
  return libm(static_cast<double (*)(double)>(&::sin), x);
}
inline double cos(double x) {
  if (std::isinf(x)) throw std::domain_error("math domain error");
  return libm(static_cast<double (*)(double)>(&::cos), x);
}

/// math.atan2: CPython's m_atan2 (its own special cases, then the C library's atan2).
inline double atan2(double y, double x) {
  const double pi = 3.141592653589793238462643383279502884197;
  if (std::isnan(x) || std::isnan(y)) return std::nan("");
  if (std::isinf(y)) {
    if (std::isinf(x)) return std::copysign(std::copysign(1.0, x) == 1.0 ? 0.25 * pi : 0.75 * pi, y);
    return std::copysign(0.5 * pi, y);
  }
  if (std::isinf(x) || y == 0.0) {
    if (std::copysign(1.0, x) == 1.0) return std::copysign(0.0, y);
    return std::copysign(pi, y);
  }
  return libm2(static_cast<double (*)(double, double)>(&::atan2), y, x);
}

/// x ** 2.0 on Python floats: CPython's float_pow (the C library's pow, OverflowError when it
/// overflows or reports a range error on a non-zero result).
inline double pow2(double x) {
  if (std::isnan(x)) return x;
  if (std::isinf(x)) return std::fabs(x);
  if (x == 0.0) return 0.0;
  double v = std::fabs(x);  // an even integer power: the sign of x does not matter
  if (v == 1.0) return 1.0;
  errno = 0;
  double r = libm2(static_cast<double (*)(double, double)>(&::pow), v, 2.0);
  if (errno == 0) {
    if (std::isinf(r)) errno = ERANGE;
  } else if (errno == ERANGE && r == 0.0) {
    errno = 0;
  }
  if (errno != 0) {
    errno = 0;
    throw std::overflow_error("(34, 'Numerical result out of range')");
  }
  return r;
}

/// math.atan (never an error), math.asin (ValueError outside [-1, 1]): the C library's.
inline double atan(double x) { return libm(static_cast<double (*)(double)>(&::atan), x); }
inline double asin(double x) {
  if (!std::isnan(x) && (x < -1.0 || x > 1.0)) throw std::domain_error("math domain error");
  return libm(static_cast<double (*)(double)>(&::asin), x);
}
/// math.log of a float: CPython's m_log (ValueError for x <= 0), else the C library's log.
inline double log(double x) {
  if (std::isnan(x)) return x;
  if (!(x > 0.0)) throw std::domain_error("math domain error");
  if (std::isinf(x)) return x;
  return libm(static_cast<double (*)(double)>(&::log), x);
}
/// math.log1p: ValueError for x <= -1, else the C library's log1p (0 and -0 kept).
inline double log1p(double x) {
  if (std::isnan(x)) return x;
  if (x <= -1.0) throw std::domain_error("math domain error");
  if (x == 0.0) return x;
  return libm(static_cast<double (*)(double)>(&::log1p), x);
}
/// x ** y on Python floats for a y that is not an integer (1.5, ...): CPython's float_pow.
inline double pow(double x, double y) {
  if (y == 0.0) return 1.0;
  if (std::isnan(x)) return y == 0.0 ? 1.0 : x;
  if (std::isnan(y)) return x == 1.0 ? 1.0 : y;
  if (x == 0.0) {
    if (y < 0.0) throw ZeroDivisionError("0.0 cannot be raised to a negative power");
    return 0.0;
  }
  if (x < 0.0 && y != std::floor(y)) throw std::domain_error("negative number cannot be raised to a fractional power");
  if (x == 1.0) return 1.0;
  errno = 0;
  double r = libm2(static_cast<double (*)(double, double)>(&::pow), x, y);
  if (std::isinf(r) && std::isfinite(x) && std::isfinite(y)) {
    errno = 0;
    throw std::overflow_error("(34, 'Numerical result out of range')");
  }
  errno = 0;
  return r;
}

/// max(a, b) and min(a, b) of Python floats: the first argument unless the second compares
/// greater (smaller), so a NaN first wins and a NaN second is passed over.
inline double max(double a, double b) { return b > a ? b : a; }
inline double min(double a, double b) { return b < a ? b : a; }

/// sum(values) of Python 3.11 floats: left to right from 0.
inline double sum(const VecX& v) {
  double s = 0.0;
  for (Eigen::Index i = 0; i < v.size(); ++i) s += v[i];
  return s;
}

namespace detail {
struct DoubleLength {
  double hi, lo;
};
inline DoubleLength dl_fast_sum(double a, double b) {
  double x = a + b;
  double y = (a - x) + b;
  return {x, y};
}
inline DoubleLength dl_mul(double x, double y) {
  double z = x * y;
  double zz = std::fma(x, y, -z);  // exact (the C library's fma when the CPU has none)
  return {z, zz};
}
/// CPython 3.12+'s vector_norm (Modules/mathmodule.c), the kernel of math.hypot: error-free
/// squares by fma, a compensated sum, one differential correction of the square root.
inline double vector_norm_312(int n, double* vec, double max, bool found_nan) {
  double x, h, scale, csum = 1.0, frac1 = 0.0, frac2 = 0.0;
  DoubleLength pr, sm;
  int max_e;
  if (std::isinf(max)) return max;
  if (found_nan) return std::nan("");
  if (max == 0.0 || n <= 1) return max;
  std::frexp(max, &max_e);
  if (max_e < -1023) {
    const double dbl_min = 2.2250738585072014e-308;
    for (int i = 0; i < n; i++) vec[i] /= dbl_min;
    return dbl_min * vector_norm_312(n, vec, max / dbl_min, found_nan);
  }
  scale = std::ldexp(1.0, -max_e);
  for (int i = 0; i < n; i++) {
    x = vec[i];
    x *= scale;
    pr = dl_mul(x, x);
    sm = dl_fast_sum(csum, pr.hi);
    csum = sm.hi;
    frac1 += pr.lo;
    frac2 += sm.lo;
  }
  h = std::sqrt(csum - 1.0 + (frac1 + frac2));
  pr = dl_mul(-h, h);
  sm = dl_fast_sum(csum, pr.hi);
  csum = sm.hi;
  frac1 += pr.lo;
  frac2 += sm.lo;
  x = csum - 1.0 + (frac1 + frac2);
  h += x / (2.0 * h);
  return h / scale;
}

/// CPython 3.10/3.11's vector_norm: Veltkamp-Dekker squares, three compensations, and a division
/// by the largest entry (not a rescaling) when it is subnormal.
inline double vector_norm_311(int n, const double* vec, double max, bool found_nan) {
  const double T27 = 134217729.0;  // ldexp(1.0, 27) + 1.0
  double x, scale, oldcsum, csum = 1.0, frac1 = 0.0, frac2 = 0.0, frac3 = 0.0;
  double t, hi, lo, h;
  int max_e;
  if (std::isinf(max)) return max;
  if (found_nan) return std::nan("");
  if (max == 0.0 || n <= 1) return max;
  std::frexp(max, &max_e);
  if (max_e >= -1023) {
    scale = std::ldexp(1.0, -max_e);
    for (int i = 0; i < n; i++) {
      x = vec[i];
      x *= scale;
      t = x * T27;
      hi = t - (t - x);
      lo = x - hi;
      x = hi * hi;
      oldcsum = csum;
      csum += x;
      frac1 += (oldcsum - csum) + x;
      x = 2.0 * hi * lo;
      oldcsum = csum;
      csum += x;
      frac2 += (oldcsum - csum) + x;
      frac3 += lo * lo;
    }
    h = std::sqrt(csum - 1.0 + (frac1 + frac2 + frac3));
    x = h;
    t = x * T27;
    hi = t - (t - x);
    lo = x - hi;
    x = -hi * hi;
    oldcsum = csum;
    csum += x;
    frac1 += (oldcsum - csum) + x;
    x = -2.0 * hi * lo;
    oldcsum = csum;
    csum += x;
    frac2 += (oldcsum - csum) + x;
    x = -lo * lo;
    oldcsum = csum;
    csum += x;
    frac3 += (oldcsum - csum) + x;
    x = csum - 1.0 + (frac1 + frac2 + frac3);
    return (h + x / (2.0 * h)) / scale;
  }
  for (int i = 0; i < n; i++) {
    x = vec[i];
    x /= max;
    x = x * x;
    oldcsum = csum;
    csum += x;
    frac1 += (oldcsum - csum) + x;
  }
  return max * std::sqrt(csum - 1.0 + frac1);
}
}  // namespace detail

/// The CPython whose math.hypot the twins run (3.10/3.11 and 3.12+ differ in the last bit now and
/// then, and for subnormals); the Python module sets it to its own, a C++ host keeps 3.12+.
inline int& python_minor() {
  static int minor = 12;
  return minor;
}

namespace detail {
/// math.hypot of the n magnitudes ``v`` (already |x|): CPython's vector_norm, as the running
/// Python's version computes it.
inline double hypot_of(double* v, int n) {
  double max = 0.0;
  bool found_nan = false;
  for (int k = 0; k < n; ++k) {
    found_nan |= std::isnan(v[k]);
    if (v[k] > max) max = v[k];
  }
  if (python_minor() < 12) return vector_norm_311(n, v, max, found_nan);
  return vector_norm_312(n, v, max, found_nan);
}
}  // namespace detail

/// math.hypot(x, y): CPython's algorithm on two values.
inline double hypot(double x, double y) {
  double v[2] = {std::fabs(x), std::fabs(y)};
  return detail::hypot_of(v, 2);
}

/// math.hypot(x, y, z): CPython's algorithm, not the C library's hypot.
inline double hypot(double x, double y, double z) {
  double v[3] = {std::fabs(x), std::fabs(y), std::fabs(z)};
  return detail::hypot_of(v, 3);
}

}  // namespace py

// ------------------------------------------------------------------------- numpy's elementwise
namespace np {
/// np.maximum / np.minimum of two floats: a NaN in either propagates.
inline double maximum(double a, double b) { return (a >= b || a != a) ? a : b; }
inline double minimum(double a, double b) { return (a <= b || a != a) ? a : b; }
/// np.hypot of two floats: the C library's hypot (npy_hypot).
inline double hypot(double a, double b) {
  return py::libm2(static_cast<double (*)(double, double)>(&::hypot), a, b);
}
/// np.argmin of a float vector: the first NaN if there is one, else the first smallest.
inline Eigen::Index argmin(const VecX& d) {
  Eigen::Index best = 0;
  for (Eigen::Index i = 0; i < d.size(); ++i) {
    if (std::isnan(d[i])) return i;
    if (d[i] < d[best]) best = i;
  }
  return best;
}
inline VecX clip(const VecX& q, const VecX& lower, const VecX& upper) {  // np.minimum(np.maximum(q, lo), hi)
  VecX out(q.size());
  for (Eigen::Index i = 0; i < q.size(); ++i) out[i] = minimum(maximum(q[i], lower[i]), upper[i]);
  return out;
}
}  // namespace np

// ------------------------------------------------------------------------ numpy's BLAS / LAPACK
namespace blas {
using i64 = std::int64_t;
enum : int { RowMajor = 101, ColMajor = 102, NoTrans = 111, Trans = 112, Upper = 121 };

/// CBLAS with 64-bit integers (numpy's scipy-openblas64_) and LAPACK's dgesv with 32-bit
/// integers (scipy.linalg.lapack's): the routines the twins' numpy and scipy calls end in.
struct Routines {
  void (*dgemm)(int, int, int, i64, i64, i64, double, const double*, i64, const double*, i64, double,
                double*, i64) = nullptr;
  void (*dgemv)(int, int, i64, i64, double, const double*, i64, const double*, i64, double, double*,
                i64) = nullptr;
  void (*dsyrk)(int, int, int, i64, i64, double, const double*, i64, double, double*, i64) = nullptr;
  double (*ddot)(i64, const double*, i64, const double*, i64) = nullptr;
  void (*dgesv)(const int*, const int*, double*, const int*, int*, double*, const int*, int*) = nullptr;
  /// numpy.linalg's (ILP64 Fortran dgesv of its OpenBLAS: scipy_dgesv_64_); optional
  void (*dgesv64)(const i64*, const i64*, double*, const i64*, i64*, double*, const i64*, i64*) = nullptr;
  bool complete() const { return dgemm && dgemv && dsyrk && ddot && dgesv; }
};
/// The process's routines; all null (the plain loops and Eigen) until a loader sets them.
inline Routines& routines() {
  static Routines r;
  return r;
}

namespace detail {
/// Element (r, c) of a matrix stored in `order` with leading dimension ld, transposed if `trans`.
inline double at(const double* a, int order, int trans, i64 ld, i64 r, i64 c) {
  if (trans == Trans) std::swap(r, c);
  return order == RowMajor ? a[r * ld + c] : a[c * ld + r];
}
}  // namespace detail

/// C = op(A) op(B) (alpha 1, beta 0) as cblas_dgemm; without BLAS numpy's plain loop.
inline void gemm(int order, int ta, int tb, i64 m, i64 n, i64 k, const double* a, i64 lda, const double* b,
                 i64 ldb, double* c, i64 ldc) {
  if (auto f = routines().dgemm) return f(order, ta, tb, m, n, k, 1.0, a, lda, b, ldb, 0.0, c, ldc);
  for (i64 i = 0; i < m; ++i)
    for (i64 j = 0; j < n; ++j) {
      double s = 0.0;
      for (i64 p = 0; p < k; ++p) s += detail::at(a, order, ta, lda, i, p) * detail::at(b, order, tb, ldb, p, j);
      (order == RowMajor ? c[i * ldc + j] : c[j * ldc + i]) = s;
    }
}

/// y = op(A) x (A is m x n as stored; alpha 1, beta 0, incy 1) as cblas_dgemv.
inline void gemv(int order, int trans, i64 m, i64 n, const double* a, i64 lda, const double* x, i64 incx,
                 double* y) {
  if (auto f = routines().dgemv) return f(order, trans, m, n, 1.0, a, lda, x, incx, 0.0, y, 1);
  const i64 rows = trans == Trans ? n : m, cols = trans == Trans ? m : n;
  for (i64 i = 0; i < rows; ++i) {
    double s = 0.0;
    for (i64 p = 0; p < cols; ++p) s += detail::at(a, order, trans, lda, i, p) * x[p * incx];
    y[i] = s;
  }
}

/// The upper triangle of C = A A^T (A n x k, not transposed; alpha 1, beta 0) as cblas_dsyrk.
inline void syrk_upper(int order, i64 n, i64 k, const double* a, i64 lda, double* c, i64 ldc) {
  if (auto f = routines().dsyrk) return f(order, Upper, NoTrans, n, k, 1.0, a, lda, 0.0, c, ldc);
  for (i64 i = 0; i < n; ++i)
    for (i64 j = i; j < n; ++j) {
      double s = 0.0;
      for (i64 p = 0; p < k; ++p) s += detail::at(a, order, NoTrans, lda, i, p) * detail::at(a, order, NoTrans, lda, j, p);
      (order == RowMajor ? c[i * ldc + j] : c[j * ldc + i]) = s;
    }
}

/// numpy's DOUBLE_dot of two strided vectors: 0.0 + cblas_ddot (its plain loop without BLAS).
inline double dot(i64 n, const double* x, i64 incx, const double* y, i64 incy) {
  if (auto f = routines().ddot) return 0.0 + f(n, x, incx, y, incy);
  double s = 0.0;
  for (i64 i = 0; i < n; ++i) s += x[i * incx] * y[i * incy];
  return s;
}

/// A x = b for a column-major n x n A (overwritten) and b (overwritten by x): LAPACK's info.
inline int gesv(int n, double* a, double* b) {
  if (auto f = routines().dgesv) {
    int nrhs = 1, lda = n, ldb = n, info = 0;
    std::vector<int> ipiv(static_cast<size_t>(n));
    f(&n, &nrhs, a, &lda, ipiv.data(), b, &ldb, &info);
    return info;
  }
  Eigen::Map<Eigen::MatrixXd> A(a, n, n);
  Eigen::Map<Eigen::VectorXd> B(b, n);
  Eigen::PartialPivLU<Eigen::MatrixXd> lu(A);
  for (int i = 0; i < n; ++i)
    if (lu.matrixLU()(i, i) == 0.0) return i + 1;  // dgetrf's exactly singular U
  B = lu.solve(Eigen::VectorXd(B));
  return 0;
}

/// np.linalg.solve(A, b) of an n x n A (column-major, as numpy linearises it) and a vector b,
/// both overwritten: numpy's own dgesv (ILP64) when set, else the LP64 one, else Eigen's LU.
inline int gesv_numpy(int n, double* a, double* b) {
  if (auto f = routines().dgesv64) {
    i64 nn = n, nrhs = 1, lda = n, ldb = n, info = 0;
    std::vector<i64> ipiv(static_cast<size_t>(n));
    f(&nn, &nrhs, a, &lda, ipiv.data(), b, &ldb, &info);
    return static_cast<int>(info);
  }
  return gesv(n, a, b);
}
}  // namespace blas

// ------------------------------------------------------------------------------- runtime/se3.py
/// runtime/se3.py:log3_floats. The rotation vector of a rotation given by its entries.
inline Vec3 log3_floats(double r00, double r01, double r02, double r10, double r11, double r12, double r20,
                        double r21, double r22) {
  double c = 0.5 * (r00 + r11 + r22 - 1.0);
  double x = 0.5 * (r21 - r12), y = 0.5 * (r02 - r20), z = 0.5 * (r10 - r01);
  if (c < -0.85) {
    Eigen::Matrix3d R;
    R << r00, r01, r02, r10, r11, r12, r20, r21, r22;
    return pinocchio::log3(R);
  }
  double s = py::sqrt(x * x + y * y + z * z);
  double k;
  if (s < 1e-5)
    k = 1.0 + py::div(s * s, 6.0);
  else
    k = py::div(py::atan2(s, c), s);
  return Vec3(x * k, y * k, z * k);
}

/// runtime/se3.py:exp3_floats. Rodrigues' formula on floats (series coefficients near zero).
inline Rot exp3_floats(double x, double y, double z) {
  double t2 = x * x + y * y + z * z;
  double a, b;
  if (t2 < 1e-8) {
    a = 1.0 - py::div(t2, 6.0) * (1.0 - py::div(t2, 20.0));
    b = 0.5 - py::div(t2, 24.0) * (1.0 - py::div(t2, 30.0));
  } else {
    double t = py::sqrt(t2);
    a = py::div(py::sin(t), t);
    b = py::div(1.0 - py::cos(t), t2);
  }
  double xx = b * x * x, yy = b * y * y, zz = b * z * z, xy = b * x * y, xz = b * x * z, yz = b * y * z;
  double ax = a * x, ay = a * y, az = a * z;
  Rot R;
  R << 1.0 - yy - zz, xy - az, xz + ay,  //
      xy + az, 1.0 - xx - zz, yz - ax,   //
      xz - ay, yz + ax, 1.0 - xx - yy;
  return R;
}

/// runtime/se3.py:inverse. T[B <- A] of a rigid T[A <- B] on floats: (R^T, -R^T t).
inline Pose se3_inverse(const Pose& T) {
  const double a = T(0, 0), b = T(0, 1), c = T(0, 2), x = T(0, 3), d = T(1, 0), e = T(1, 1), f = T(1, 2),
               y = T(1, 3), g = T(2, 0), h = T(2, 1), i = T(2, 2), z = T(2, 3);
  Pose out;
  out << a, d, g, -(a * x + d * y + g * z),  //
      b, e, h, -(b * x + e * y + h * z),     //
      c, f, i, -(c * x + f * y + i * z),     //
      0.0, 0.0, 0.0, 1.0;
  return out;
}

/// runtime/se3.py:rotation_angle. |log3(R)| by math.hypot.
inline double rotation_angle(const Eigen::Matrix3d& R) {
  Vec3 w = pinocchio::log3(R);
  return py::hypot(w[0], w[1], w[2]);
}

/// runtime/se3.py:project_rotation, its SVD branch (the branch _rigid takes): U V^T, the last
/// column of U negated for a reflection. numpy's SVD is LAPACK's gesdd, this is Eigen's Jacobi
/// SVD: the two agree to rounding (about 1e-16), not bit for bit.
inline Eigen::Matrix3d project_rotation_svd(const Eigen::Matrix3d& R) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d U = svd.matrixU();
  const Eigen::Matrix3d& V = svd.matrixV();
  Eigen::Matrix3d Q = U * V.transpose();
  if (Q.determinant() < 0.0) {
    U.col(2) = -U.col(2);
    Q = U * V.transpose();
  }
  return Q;
}

namespace detail {
/// np.cross of two 3-vectors given by pointer and stride (numpy's multiply, then subtract).
inline Vec3 cross(const double* a, blas::i64 sa, const double* b, blas::i64 sb) {
  const double a0 = a[0], a1 = a[sa], a2 = a[2 * sa], b0 = b[0], b1 = b[sb], b2 = b[2 * sb];
  double t0 = a1 * b2, t1 = a2 * b1;
  double u0 = a2 * b0, u1 = a0 * b2;
  double v0 = a0 * b1, v1 = a1 * b0;
  return Vec3(t0 - t1, u0 - u1, v0 - v1);
}
/// np.argmin(np.abs(v)): the first minimum, or the first NaN.
inline int argmin_abs(const double* v, blas::i64 stride) {
  int idx = 0;
  double mp = std::fabs(v[0]);
  if (std::isnan(mp)) return 0;
  for (int i = 1; i < 3; ++i) {
    double x = std::fabs(v[i * stride]);
    if (!(x >= mp)) {
      mp = x;
      idx = i;
      if (std::isnan(mp)) break;
    }
  }
  return idx;
}
}  // namespace detail

/// runtime/se3.py:align. The smallest rotation R with R a = b, for unit vectors a (given by
/// pointer and stride: the twin passes a column of a pose) and b; row-major, as numpy holds it.
inline Rot align(const double* a, blas::i64 sa, const Vec3& b) {
  Vec3 axis = detail::cross(a, sa, b.data(), 1);
  double s = py::sqrt(blas::dot(3, axis.data(), 1, axis.data(), 1));
  double c = blas::dot(3, a, sa, b.data(), 1);
  if (s > 1e-12) {
    double k = py::div(py::atan2(s, c), s);
    return Rot(pinocchio::exp3(Vec3(axis[0] * k, axis[1] * k, axis[2] * k)));
  }
  if (c > 0.0) return Rot::Identity();
  Vec3 e = Vec3::Zero();
  e[detail::argmin_abs(a, sa)] = 1.0;
  Vec3 perp = detail::cross(a, sa, e.data(), 1);
  double k = py::div(3.141592653589793, py::sqrt(blas::dot(3, perp.data(), 1, perp.data(), 1)));
  return Rot(pinocchio::exp3(Vec3(perp[0] * k, perp[1] * k, perp[2] * k)));
}

// ------------------------------------------------------------------------ runtime/primitives.py
/// runtime/primitives.py:compose. a @ b of two (4, 4) C arrays: numpy's dgemm.
inline Pose compose(const Pose& a, const Pose& b) {
  Pose out;
  blas::gemm(blas::RowMajor, blas::NoTrans, blas::NoTrans, 4, 4, 4, a.data(), 4, b.data(), 4, out.data(), 4);
  return out;
}

/// runtime/primitives.py:inverse. (R^T, -R^T t): the product as numpy computes -r.T @ t[:3, 3]
/// (-r.T is an F-ordered array, t[:3, 3] a column with stride 4).
inline Pose inverse(const Pose& t) {
  Pose out = Pose::Identity();
  out.topLeftCorner<3, 3>() = t.topLeftCorner<3, 3>().transpose();
  double neg[9];  // -r.T in F order: the memory of -r in row-major order
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) neg[3 * i + j] = -t(i, j);
  double y[3];
  blas::gemv(blas::RowMajor, blas::Trans, 3, 3, neg, 3, t.data() + 3, 4, y);
  for (int i = 0; i < 3; ++i) out(i, 3) = y[i];
  return out;
}

/// runtime/primitives.py:transform_point. R p + t: numpy's gemv on the 3x3 view, then the sum.
inline Vec3 transform_point(const Pose& t, const Vec3& p) {
  double y[3];
  blas::gemv(blas::ColMajor, blas::Trans, 3, 3, t.data(), 4, p.data(), 1, y);
  return Vec3(y[0] + t(0, 3), y[1] + t(1, 3), y[2] + t(2, 3));
}

// -------------------------------------------------------------------- runtime/ops/geometry.py
/// runtime/ops/geometry.py:aligned. The pose of a position with the reference frame's axes.
inline Pose aligned(const Vec3& p) {
  Pose t = Pose::Identity();
  t(0, 3) = p[0];
  t(1, 3) = p[1];
  t(2, 3) = p[2];
  return t;
}

// ------------------------------------------------------------------ runtime/ops/kinematics.py
/// runtime/ops/kinematics.py:KinematicModel. Pinocchio model + its scratch data, the
/// end-effector frame and the joint limits; one per Python model, not for two threads at once.
struct KinematicModel {
  pinocchio::Model model;
  pinocchio::Data data;
  pinocchio::FrameIndex frame_id;
  VecX lower, upper;
  Eigen::Index nq;

  KinematicModel(pinocchio::Model m, const std::string& frame)
      : model(std::move(m)), data(model), frame_id(0), nq(model.nq) {
    if (!model.existFrame(frame)) throw std::invalid_argument("the kinematic model has no frame '" + frame + "'");
    frame_id = model.getFrameId(frame);
    lower = model.lowerPositionLimit;
    upper = model.upperPositionLimit;
  }
  KinematicModel(const KinematicModel&) = delete;
  KinematicModel& operator=(const KinematicModel&) = delete;
};

namespace detail {
inline void check_joints(const KinematicModel& km, const VecX& q) {
  if (q.size() != km.nq)
    throw std::invalid_argument("expected " + std::to_string(km.nq) + " joint positions, got shape (" +
                                std::to_string(q.size()) + ",)");
}
inline void check_sizes(const VecX& a, const VecX& b, const VecX& c) {
  if (a.size() != b.size() || a.size() != c.size())
    throw std::invalid_argument("operands could not be broadcast together: sizes " + std::to_string(a.size()) +
                                ", " + std::to_string(b.size()) + ", " + std::to_string(c.size()));
}
/// kinematics.py:_frame_pose. Forward kinematics and the frame's placement.
inline const pinocchio::SE3& frame_pose(KinematicModel& km, const VecX& q) {
  pinocchio::forwardKinematics(km.model, km.data, q);
  return pinocchio::updateFramePlacement(km.model, km.data, km.frame_id);
}
}  // namespace detail

/// runtime/ops/kinematics.py:motors_to_joints. Θ = (m - offset) / gear.
inline VecX motors_to_joints(const VecX& m, const VecX& gear, const VecX& offset) {
  detail::check_sizes(m, gear, offset);
  return ((m - offset).array() / gear.array()).matrix();
}

/// runtime/ops/kinematics.py:joints_to_motors. m = gear * Θ + offset.
inline VecX joints_to_motors(const VecX& theta, const VecX& gear, const VecX& offset) {
  detail::check_sizes(theta, gear, offset);
  VecX out(theta.size());
  for (Eigen::Index i = 0; i < theta.size(); ++i) {
    double g = gear[i] * theta[i];  // a product, then a sum: no fused multiply-add
    out[i] = g + offset[i];
  }
  return out;
}

/// runtime/ops/kinematics.py:forward_kinematics. T[0 <- E] for joint positions Θ.
inline Pose forward_kinematics(KinematicModel& km, const VecX& theta) {
  detail::check_joints(km, theta);
  return Pose(detail::frame_pose(km, theta).toHomogeneousMatrix());
}

/// runtime/ops/kinematics.py:_rigid. The rotation (re-orthonormalised) and translation of a
/// rigid T given within 1e-6, or nothing (non-finite, last row off, not a rotation).
inline std::optional<std::pair<Eigen::Matrix3d, Vec3>> rigid(const Pose& T) {
  const double a = T(0, 0), b = T(0, 1), c = T(0, 2), x = T(0, 3), d = T(1, 0), e = T(1, 1), f = T(1, 2),
               y = T(1, 3), g = T(2, 0), h = T(2, 1), i = T(2, 2), z = T(2, 3), p0 = T(3, 0), p1 = T(3, 1),
               p2 = T(3, 2), p3 = T(3, 3);
  if (!std::isfinite(a + b + c + x + d + e + f + y + g + h + i + z + p0 + p1 + p2 + p3)) return std::nullopt;
  double off = py::max(py::max(py::max(std::fabs(p0), std::fabs(p1)), std::fabs(p2)), std::fabs(p3 - 1.0));
  if (off > 1e-9) return std::nullopt;
  const double e00 = a * a + d * d + g * g - 1.0, e11 = b * b + e * e + h * h - 1.0,
               e22 = c * c + f * f + i * i - 1.0;
  const double e01 = a * b + d * e + g * h, e02 = a * c + d * f + g * i, e12 = b * c + e * f + h * i;
  double worst = std::fabs(e00);
  for (double v : {e11, e22, e01, e02, e12}) worst = py::max(worst, std::fabs(v));
  if (worst >= 1e-6) return std::nullopt;
  double det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g);
  if (det <= 0.0) return std::nullopt;
  Eigen::Matrix3d R;
  if (worst > 1e-12) {
    Eigen::Matrix3d M;
    M << a, b, c, d, e, f, g, h, i;
    R = project_rotation_svd(M);
  } else {
    R << a - 0.5 * (a * e00 + b * e01 + c * e02), b - 0.5 * (a * e01 + b * e11 + c * e12),
        c - 0.5 * (a * e02 + b * e12 + c * e22),  //
        d - 0.5 * (d * e00 + e * e01 + f * e02), e - 0.5 * (d * e01 + e * e11 + f * e12),
        f - 0.5 * (d * e02 + e * e12 + f * e22),  //
        g - 0.5 * (g * e00 + h * e01 + i * e02), h - 0.5 * (g * e01 + h * e11 + i * e12),
        i - 0.5 * (g * e02 + h * e12 + i * e22);
  }
  return std::make_pair(R, Vec3(x, y, z));
}

namespace detail {
constexpr int IK_MAX_ITER = 40;        // kinematics.py:_IK_MAX_ITER
constexpr double IK_STOP = 1e-8;       // kinematics.py:_IK_STOP
constexpr double IK_TOL_POS = 1e-6;    // kinematics.py:_IK_TOL_POS
constexpr double IK_TOL_ROT = 1e-6;    // kinematics.py:_IK_TOL_ROT
constexpr double IK_MAX_STEP = 0.3;    // kinematics.py:_IK_MAX_STEP

/// kinematics.py:_solve. H x = b for the 6x6 damped normal matrix (row-major H; LAPACK gets
/// the Fortran-ordered copy f2py makes).
inline Eigen::Matrix<double, 6, 1> solve6(const Mat6R& H, const Eigen::Matrix<double, 6, 1>& b) {
  Eigen::Matrix<double, 6, 6> A = H;  // column-major copy
  Eigen::Matrix<double, 6, 1> x = b;
  if (blas::gesv(6, A.data(), x.data()) != 0) throw LinAlgError("Singular matrix");
  return x;
}

/// The IK's step dq = Je^T (Je Je^T + damping)^-1 err, with the twin's numpy calls: syrk of
/// np.dot(Je, Je.T), the triangle copy, += c * eye(6), dgesv, gemv of np.dot(Je.T, x).
inline VecX newton_step(const Mat6xR& Je, const Eigen::Matrix<double, 6, 1>& err, double e2) {
  const blas::i64 nv = Je.cols();
  Mat6R H = Mat6R::Zero();
  blas::syrk_upper(blas::RowMajor, 6, nv, Je.data(), nv, H.data(), 6);
  for (int r = 0; r < 6; ++r)
    for (int c = r + 1; c < 6; ++c) H(c, r) = H(r, c);
  const double damping = 1e-10 + 1e-3 * e2;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) H(r, c) = H(r, c) + (r == c ? damping : damping * 0.0);
  Eigen::Matrix<double, 6, 1> x = solve6(H, err);
  VecX dq(nv);
  blas::gemv(blas::ColMajor, blas::NoTrans, nv, 6, Je.data(), nv, x.data(), 1, dq.data());
  return dq;
}

/// The final acceptance test: position and rotation errors of the pose reached, computed as
/// the twin does (d @ d, oMf.rotation.T @ oMdes.rotation, log3, r @ r).
inline bool accepted(const pinocchio::SE3& oMf, const pinocchio::SE3& oMdes) {
  Vec3 d = oMf.translation() - oMdes.translation();
  double dp = py::sqrt(blas::dot(3, d.data(), 1, d.data(), 1));
  Eigen::Matrix3d R1 = oMf.rotation(), R2 = oMdes.rotation();  // column-major: numpy's views
  Rot E;
  blas::gemm(blas::RowMajor, blas::NoTrans, blas::Trans, 3, 3, 3, R1.data(), 3, R2.data(), 3, E.data(), 3);
  Vec3 r = pinocchio::log3(Eigen::Matrix3d(E));
  double dr = py::sqrt(blas::dot(3, r.data(), 1, r.data(), 1));
  return dp <= IK_TOL_POS && dr <= IK_TOL_ROT;
}
}  // namespace detail

/// runtime/ops/kinematics.py:inverse_kinematics (and _inverse_kinematics). Joint positions
/// reaching `target` (T[0 <- E]) by damped Newton iterations from Θ_p, within the limits; nothing
/// when the pose is not reached within 1e-6 m / 1e-6 rad or the input is not a finite rigid pose.
inline std::optional<VecX> inverse_kinematics(KinematicModel& km, const Pose& target, const VecX& theta_p) {
  detail::check_joints(km, theta_p);
  auto rig = rigid(target);
  if (!rig || !std::isfinite(py::sum(theta_p))) return std::nullopt;
  const pinocchio::Model& pm = km.model;
  pinocchio::Data& pd = km.data;
  const pinocchio::SE3 oMdes(rig->first, rig->second);
  VecX q = np::clip(theta_p, km.lower, km.upper);
  const double stop2 = detail::IK_STOP * detail::IK_STOP;
  pinocchio::Data::Matrix6x J(6, pm.nv);
  for (int it = 0; it < detail::IK_MAX_ITER; ++it) {
    pinocchio::computeJointJacobians(pm, pd, q);
    const pinocchio::SE3& oMf = pinocchio::updateFramePlacement(pm, pd, km.frame_id);
    const pinocchio::SE3 iMd = oMf.actInv(oMdes);
    const Eigen::Matrix<double, 6, 1> err = pinocchio::log6(iMd).toVector();
    const Vec3& t = iMd.translation();
    const double v0 = err[0], v1 = err[1], v2 = err[2], w0 = err[3], w1 = err[4], w2 = err[5];
    if (t[0] * t[0] + t[1] * t[1] + t[2] * t[2] < stop2 && w0 * w0 + w1 * w1 + w2 * w2 < stop2) return q;
    const double e2 = v0 * v0 + v1 * v1 + v2 * v2 + w0 * w0 + w1 * w1 + w2 * w2;
    J.setZero();
    pinocchio::getFrameJacobian(pm, pd, km.frame_id, pinocchio::LOCAL, J);
    Mat6xR Je = J;
    if (e2 > 1e-6) {
      Eigen::Matrix<double, 6, 6> Jl;
      pinocchio::Jlog6(iMd.inverse(), Jl);
      const Mat6R Jlr = Jl;
      Mat6xR P(6, pm.nv);
      blas::gemm(blas::RowMajor, blas::NoTrans, blas::NoTrans, 6, pm.nv, 6, Jlr.data(), 6, Je.data(), pm.nv,
                 P.data(), pm.nv);
      Je = P;
    }
    VecX dq = detail::newton_step(Je, err, e2);
    double n = std::fabs(dq[0]);  // max(map(abs, dq.tolist()))
    for (Eigen::Index k = 1; k < dq.size(); ++k) n = py::max(n, std::fabs(dq[k]));
    if (n > detail::IK_MAX_STEP) {
      const double k = py::div(detail::IK_MAX_STEP, n);
      for (Eigen::Index j = 0; j < dq.size(); ++j) dq[j] = dq[j] * k;
    }
    VecX step = q + dq;
    VecX q_new = np::clip(step, km.lower, km.upper);
    bool same = true;
    for (Eigen::Index j = 0; j < q.size(); ++j) same = same && q_new[j] == q[j];
    if (same) break;  // stuck (at a limit or singular)
    q = q_new;
  }
  const pinocchio::SE3 oMf = detail::frame_pose(km, q);
  if (detail::accepted(oMf, oMdes)) return q;
  return std::nullopt;
}

// ---------------------------------------------------------------------- runtime/ops/motion.py
namespace detail {
inline bool all_finite(std::initializer_list<double> values) {
  for (double v : values)
    if (!std::isfinite(v)) return false;
  return true;
}
/// motion.py:_desired_velocity. The servo law's velocity toward the displacement d.
inline Vec3 desired_velocity(const Vec3& d, double gain, double dt, double s_max, double acc) {
  double dist = py::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  if (dist <= 0.0) return Vec3::Zero();
  double s_brake = -acc * dt + py::sqrt(py::pow2(acc * dt) + 2.0 * acc * dist);
  double k = py::div(py::max(py::min(py::min(s_max, gain * dist), s_brake), 0.0), dist);
  return Vec3(d[0] * k, d[1] * k, d[2] * k);
}
/// motion.py:_toward. v0 moved toward v1 by at most `step`, at most s_max long.
inline Vec3 toward(const Vec3& v0, const Vec3& v1, double step, double s_max) {
  double dx = v1[0] - v0[0], dy = v1[1] - v0[1], dz = v1[2] - v0[2];
  double n = py::sqrt(dx * dx + dy * dy + dz * dz);
  if (n > step) {
    double k = py::div(step, n);
    dx = dx * k, dy = dy * k, dz = dz * k;
  }
  double x = v0[0] + dx, y = v0[1] + dy, z = v0[2] + dz;
  double s = py::sqrt(x * x + y * y + z * z);
  if (s > s_max) {
    double k = py::div(s_max, s);
    x = x * k, y = y * k, z = z * k;
  }
  return Vec3(x, y, z);
}
inline bool finite_pose(const Pose& P) {
  for (int i = 0; i < 16; ++i)
    if (!std::isfinite(P.data()[i])) return false;
  return true;
}
/// motion.py:_bounded_increment: the proportional law (vff none), or with a feed-forward
/// velocity vff (tracking_increment).
inline Pose bounded_increment(const std::optional<Pose>& delta, const std::optional<Vec3>& vff, double gain,
                              const Pose& Q, double dt, double v_max, double w_max, double a_max, double eps_max) {
  if (!all_finite({gain, dt, v_max, w_max, a_max, eps_max})) return Pose::Identity();
  if (dt <= 0.0 || v_max < 0.0 || w_max < 0.0 || a_max <= 0.0 || eps_max <= 0.0 || gain < 0.0)
    return Pose::Identity();
  if (!finite_pose(Q)) return Pose::Identity();
  const double r00 = Q(0, 0), r01 = Q(0, 1), r02 = Q(0, 2), tx = Q(0, 3), r10 = Q(1, 0), r11 = Q(1, 1),
               r12 = Q(1, 2), ty = Q(1, 3), r20 = Q(2, 0), r21 = Q(2, 1), r22 = Q(2, 2), tz = Q(2, 3);
  const Vec3 v0(py::div(r00 * tx + r10 * ty + r20 * tz, dt), py::div(r01 * tx + r11 * ty + r21 * tz, dt),
                py::div(r02 * tx + r12 * ty + r22 * tz, dt));
  const Vec3 l = log3_floats(r00, r01, r02, r10, r11, r12, r20, r21, r22);
  const Vec3 w0(py::div(l[0], dt), py::div(l[1], dt), py::div(l[2], dt));
  Vec3 v_des = Vec3::Zero(), w_des = Vec3::Zero();  // no (valid) target: brake to rest
  if (delta && finite_pose(*delta) && !(vff && !all_finite({(*vff)[0], (*vff)[1], (*vff)[2]}))) {
    const Pose& D = *delta;
    if (!vff) {
      v_des = desired_velocity(Vec3(D(0, 3), D(1, 3), D(2, 3)), gain, dt, v_max, a_max);
    } else {  // the proportional part within its braking distance, plus the feed-forward, at most v_max
      const Vec3 p = desired_velocity(Vec3(D(0, 3), D(1, 3), D(2, 3)), gain, dt, HUGE_VAL, a_max);
      const double x = (*vff)[0] + p[0], y = (*vff)[1] + p[1], z = (*vff)[2] + p[2];
      const double s = py::sqrt(x * x + y * y + z * z);
      const double k = s > v_max ? py::div(v_max, s) : 1.0;
      v_des = Vec3(x * k, y * k, z * k);
    }
    w_des = desired_velocity(
        log3_floats(D(0, 0), D(0, 1), D(0, 2), D(1, 0), D(1, 1), D(1, 2), D(2, 0), D(2, 1), D(2, 2)), gain, dt,
        w_max, eps_max);
  }
  const Vec3 v = toward(v0, v_des, a_max * dt, v_max);
  const Vec3 w = toward(w0, w_des, eps_max * dt, w_max);
  const Rot O = exp3_floats(w[0] * dt, w[1] * dt, w[2] * dt);
  Pose out;
  out << O(0, 0), O(0, 1), O(0, 2), v[0] * dt,  //
      O(1, 0), O(1, 1), O(1, 2), v[1] * dt,     //
      O(2, 0), O(2, 1), O(2, 2), v[2] * dt,     //
      0.0, 0.0, 0.0, 1.0;
  return out;
}
}  // namespace detail

/// runtime/ops/motion.py:realisable_increment. The desired increment T[E_p <- E_d] reduced to
/// one realisable in a period dt (velocity, acceleration and braking bounds, against the
/// previous increment); none or non-finite delta: brake to rest; bad bounds: identity.
inline Pose realisable_increment(const std::optional<Pose>& delta, double gain, const Pose& previous, double dt,
                                 double v_max, double w_max, double a_max, double eps_max) {
  return detail::bounded_increment(delta, std::nullopt, gain, previous, dt, v_max, w_max, a_max, eps_max);
}

/// runtime/ops/motion.py:tracking_increment. realisable_increment with the velocity of a moving
/// target fed forward (a free vector in E_p; none: at rest), bounded the same way.
inline Pose tracking_increment(const std::optional<Pose>& delta, const std::optional<Vec3>& velocity, double gain,
                               const Pose& previous, double dt, double v_max, double w_max, double a_max,
                               double eps_max) {
  const Vec3 vff = velocity ? *velocity : Vec3(0.0, 0.0, 0.0);
  return detail::bounded_increment(delta, vff, gain, previous, dt, v_max, w_max, a_max, eps_max);
}

/// runtime/ops/motion.py:lead. The increment T[E_c <- E_d] with the desired position moved by
/// velocity * time (frame 0's axes, turned into E_c's: numpy's dgemv on pose_c[:3, :3].T).
inline Pose lead(const Pose& increment, const Pose& pose_c, const Vec3& velocity, double time) {
  Pose out = increment;
  const double shift[3] = {velocity[0] * time, velocity[1] * time, velocity[2] * time};
  double y[3];
  blas::gemv(blas::RowMajor, blas::Trans, 3, 3, pose_c.data(), 4, shift, 1, y);
  for (int k = 0; k < 3; ++k) out(k, 3) = out(k, 3) + y[k];
  return out;
}

/// runtime/ops/motion.py:limit_to_workspace. The increment T[E_c <- E_d] limited so that the
/// desired position stays in the box and the approach axis within the cone.
inline Pose limit_to_workspace(const Pose& increment, const Pose& pose_c, const Vec3& box_min, const Vec3& box_max,
                               const Vec3& approach_axis, double cone_half_angle) {
  const double cos_limit = py::cos(cone_half_angle);
  const Pose& P = pose_c;
  const Pose& I = increment;
  double a0 = approach_axis[0], a1 = approach_axis[1], a2 = approach_axis[2];
  const double n = py::sqrt(a0 * a0 + a1 * a1 + a2 * a2);
  a0 = py::div(a0, n), a1 = py::div(a1, n), a2 = py::div(a2, n);
  const double z0 = P(0, 0) * I(0, 2) + P(0, 1) * I(1, 2) + P(0, 2) * I(2, 2),
               z1 = P(1, 0) * I(0, 2) + P(1, 1) * I(1, 2) + P(1, 2) * I(2, 2),
               z2 = P(2, 0) * I(0, 2) + P(2, 1) * I(1, 2) + P(2, 2) * I(2, 2);
  if (z0 * a0 + z1 * a1 + z2 * a2 >= cos_limit) {  // within the cone: the position alone is limited
    const double ix = I(0, 3), iy = I(1, 3), iz = I(2, 3), px = P(0, 3), py_ = P(1, 3), pz = P(2, 3);
    const double x = py::min(py::max(P(0, 0) * ix + P(0, 1) * iy + P(0, 2) * iz + px, box_min[0]), box_max[0]) - px;
    const double y = py::min(py::max(P(1, 0) * ix + P(1, 1) * iy + P(1, 2) * iz + py_, box_min[1]), box_max[1]) - py_;
    const double z = py::min(py::max(P(2, 0) * ix + P(2, 1) * iy + P(2, 2) * iz + pz, box_min[2]), box_max[2]) - pz;
    Pose out;
    out << I(0, 0), I(0, 1), I(0, 2), P(0, 0) * x + P(1, 0) * y + P(2, 0) * z,  //
        I(1, 0), I(1, 1), I(1, 2), P(0, 1) * x + P(1, 1) * y + P(2, 1) * z,     //
        I(2, 0), I(2, 1), I(2, 2), P(0, 2) * x + P(1, 2) * y + P(2, 2) * z,     //
        0.0, 0.0, 0.0, 1.0;
    return out;
  }
  const Pose desired = compose(P, I);
  Pose out = desired;
  for (int k = 0; k < 3; ++k) out(k, 3) = np::minimum(np::maximum(desired(k, 3), box_min[k]), box_max[k]);
  const Vec3 axis(a0, a1, a2);
  if (blas::dot(3, desired.data() + 2, 4, axis.data(), 1) < cos_limit) {
    const bool current_ok = blas::dot(3, P.data() + 2, 4, axis.data(), 1) >= cos_limit;
    if (current_ok) {
      out.topLeftCorner<3, 3>() = P.topLeftCorner<3, 3>();
    } else {  // rotate the desired approach axis onto the cone's boundary, keeping the rest
      const double* z = desired.data() + 2;  // desired[:3, 2], stride 4
      const double za = blas::dot(3, z, 4, axis.data(), 1);
      Vec3 perp;
      for (int k = 0; k < 3; ++k) {
        double s = za * axis[k];
        perp[k] = z[4 * k] - s;
      }
      const double pn = std::sqrt(blas::dot(3, perp.data(), 1, perp.data(), 1));  // np.linalg.norm
      if (pn > 1e-12)
        perp = Vec3(perp[0] / pn, perp[1] / pn, perp[2] / pn);
      else
        perp = Vec3(1.0, 0.0, 0.0);
      const double c = py::cos(cone_half_angle), s = py::sin(cone_half_angle);  // np.cos, np.sin
      Vec3 target;
      for (int k = 0; k < 3; ++k) {
        double ca = c * axis[k], sp = s * perp[k];
        target[k] = ca + sp;
      }
      const Rot R = align(z, 4, target);
      Rot out3;
      blas::gemm(blas::RowMajor, blas::NoTrans, blas::NoTrans, 3, 3, 3, R.data(), 3, desired.data(), 4,
                 out3.data(), 3);
      out.topLeftCorner<3, 3>() = out3;
    }
  }
  return compose(se3_inverse(P), out);
}

/// runtime/ops/motion.py:admissible_joints. Θ if finite and within the limits (1e-9), else none.
inline std::optional<VecX> admissible_joints(const KinematicModel& km, const std::optional<VecX>& theta) {
  if (!theta) return std::nullopt;
  const VecX& q = *theta;
  if (q.size() != km.lower.size()) return std::nullopt;
  for (Eigen::Index i = 0; i < q.size(); ++i) {
    const double x = q[i];
    if (!(km.lower[i] - 1e-9 <= x && x <= km.upper[i] + 1e-9) || x - x != 0.0) return std::nullopt;
  }
  return q;
}

// ------------------------------------------------------------------ runtime/ops/conditions.py
/// runtime/ops/conditions.py:held_for. held_s + dt while the condition holds, else 0.
inline double held_for(bool condition, double held_s, double dt) { return condition ? held_s + dt : 0.0; }

/// runtime/ops/conditions.py:finite. Whether every entry is finite.
inline bool finite(const double* v, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}
template <typename Derived>
inline bool finite(const Eigen::DenseBase<Derived>& v) {
  for (Eigen::Index i = 0; i < v.rows(); ++i)
    for (Eigen::Index j = 0; j < v.cols(); ++j)
      if (!std::isfinite(v(i, j))) return false;
  return true;
}

/// runtime/ops/conditions.py:finite_transform. Whether a transformation T[A <- B] has only finite entries.
inline bool finite_transform(const Pose& t) { return finite(t); }

/// runtime/ops/conditions.py:in_front. Whether a position P[C <- X] is finite and in front of the camera C (z > 0).
inline bool in_front(const Vec3& p) {
  return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]) && p[2] > 0.0;
}

/// runtime/ops/conditions.py:length. The number of waypoints of a trajectory.
inline std::int64_t length(const std::vector<Pose>& trajectory) { return static_cast<std::int64_t>(trajectory.size()); }

/// runtime/ops/conditions.py:JOINT_LIMIT_TOLERANCE
constexpr double JOINT_LIMIT_TOLERANCE = 1e-9;

/// runtime/ops/conditions.py:within_joint_limits. Finite and within the model's limits.
inline bool within_joint_limits(const KinematicModel& km, const VecX& theta) {
  if (theta.size() != km.lower.size()) return false;
  const double tol = JOINT_LIMIT_TOLERANCE;
  for (Eigen::Index i = 0; i < theta.size(); ++i) {
    const double x = theta[i];
    if (!(km.lower[i] - tol <= x && x <= km.upper[i] + tol && x - x == 0.0)) return false;
  }
  return true;
}

/// runtime/ops/conditions.py:translation_norm. |t| of T[A <- B] by math.hypot.
inline double translation_norm(const Pose& t) { return py::hypot(t(0, 3), t(1, 3), t(2, 3)); }

/// runtime/ops/conditions.py:rotation_norm. The rotation's angle, se3.rotation_angle.
inline double rotation_norm(const Pose& t) { return rotation_angle(Eigen::Matrix3d(t.topLeftCorner<3, 3>())); }


// ---------------------------------------------------------------- runtime/primitives.py (more)
/// runtime/primitives.py:rotate. T[A <- B] * V[B]: R v (numpy's dgemv on the 3x3 view).
inline Vec3 rotate(const Pose& t, const Vec3& v) {
  double y[3];
  blas::gemv(blas::ColMajor, blas::Trans, 3, 3, t.data(), 4, v.data(), 1, y);
  return Vec3(y[0], y[1], y[2]);
}

// ------------------------------------------------------------- runtime/ops/geometry.py (more)
/// runtime/ops/geometry.py:waypoint. The k-th pose of a trajectory (k clamped to it).
inline const Pose& waypoint(const std::vector<Pose>& trajectory, std::int64_t k) {
  if (trajectory.empty()) throw std::out_of_range("tuple index out of range");
  const std::int64_t last = static_cast<std::int64_t>(trajectory.size()) - 1;
  return trajectory[static_cast<size_t>(std::min(std::max(k, std::int64_t{0}), last))];
}

/// runtime/ops/geometry.py:next_waypoint. k + 1 once pose_c is within tolerance of waypoint k
/// (np.linalg.norm of the position error: numpy's ddot; target[:3, :3].T @ pose_c[:3, :3]: its
/// dgemm on the two views; se3.rotation_angle), else k.
inline std::int64_t next_waypoint(const std::vector<Pose>& trajectory, std::int64_t k, const Pose& pose_c,
                                  double tolerance) {
  if (trajectory.empty()) throw std::out_of_range("tuple index out of range");
  const std::int64_t last = static_cast<std::int64_t>(trajectory.size()) - 1;
  k = std::min(std::max(k, std::int64_t{0}), last);
  const Pose& target = trajectory[static_cast<size_t>(k)];
  const double diff[3] = {target(0, 3) - pose_c(0, 3), target(1, 3) - pose_c(1, 3), target(2, 3) - pose_c(2, 3)};
  const double err = std::sqrt(blas::dot(3, diff, 1, diff, 1));
  Rot r;
  blas::gemm(blas::RowMajor, blas::Trans, blas::NoTrans, 3, 3, 3, target.data(), 4, pose_c.data(), 4, r.data(), 3);
  const double rot = rotation_angle(Eigen::Matrix3d(r));
  if (err <= tolerance && rot <= 10 * tolerance && k < last) return k + 1;
  return k;
}

/// runtime/ops/geometry.py:moving_point. A point and its velocity: the record {position, velocity}.
struct MovingPoint {
  Vec3 position;
  Vec3 velocity;
};
inline MovingPoint moving_point(const Vec3& position, const Vec3& velocity) { return {position, velocity}; }

// --------------------------------------------------------------------- runtime/ops/scalar.py
/// runtime/ops/scalar.py:cos, sin: math.cos, math.sin.
inline double cos(double x) { return py::cos(x); }
inline double sin(double x) { return py::sin(x); }
/// runtime/ops/scalar.py:component. The k-th entry of a vector (Python's negative indices).
inline double component(const VecX& v, std::int64_t k) {
  const std::int64_t n = v.size();
  const std::int64_t i = k < 0 ? k + n : k;
  if (i < 0 || i >= n) throw std::out_of_range("index out of bounds");
  return v[i];
}

// ----------------------------------------------------------------- runtime/ops/estimation.py
namespace detail {
inline bool finite3(const Vec3& v) { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); }
struct Track {
  Vec3 p, v, a;
};
/// estimation.py:_step. One step of the alpha-beta-gamma filter (none: no estimate).
inline std::optional<Track> track_step(const std::optional<Vec3>& p, const Vec3& v, const Vec3& a,
                                       const std::optional<Vec3>& z, bool is_new, double since, double dt,
                                       double latency, double alpha, double beta, double gamma, double coast) {
  std::optional<Vec3> zz, pp;
  if (is_new && z && finite3(*z)) zz = *z;
  if (p && finite3(*p)) pp = *p;
  Vec3 vv = finite3(v) ? v : Vec3::Zero();
  Vec3 aa = finite3(a) ? a : Vec3::Zero();
  if (!zz && (!pp || !(std::isfinite(since) && since <= coast))) return std::nullopt;
  if (!pp) {
    if (!zz) return std::nullopt;
    return Track{*zz, Vec3::Zero(), Vec3::Zero()};
  }
  Vec3 P = *pp;
  if (zz) {
    const double interval = since + dt;
    if (std::isfinite(interval) && interval > 0.0) {
      const double half_l2 = 0.5 * latency * latency;
      const double kb = py::div(beta, interval), kg = py::div(2.0 * gamma, interval * interval);  // (may underflow: ZeroDivisionError)
      Vec3 r;
      for (int i = 0; i < 3; ++i) {
        const double vl = vv[i] * latency, ah = aa[i] * half_l2;
        const double back = P[i] - vl;
        r[i] = (*zz)[i] - (back + ah);
      }
      for (int i = 0; i < 3; ++i) {
        const double ar = alpha * r[i], br = kb * r[i], gr = kg * r[i];
        P[i] = P[i] + ar;
        vv[i] = vv[i] + br;
        aa[i] = aa[i] + gr;
      }
    }
  }
  const double half_dt2 = 0.5 * dt * dt;
  Track out;
  for (int i = 0; i < 3; ++i) {
    const double vd = vv[i] * dt, ah = aa[i] * half_dt2, ad = aa[i] * dt;
    const double moved = P[i] + vd;
    out.p[i] = moved + ah;
    out.v[i] = vv[i] + ad;
  }
  out.a = aa;
  return out;
}
}  // namespace detail

/// runtime/ops/estimation.py:tracked_position. The estimated position at the next step.
inline std::optional<Vec3> tracked_position(const std::optional<Vec3>& p, const Vec3& v, const Vec3& a,
                                            const std::optional<Vec3>& z, bool is_new, double since, double dt,
                                            double latency, double alpha, double beta, double gamma, double coast) {
  auto s = detail::track_step(p, v, a, z, is_new, since, dt, latency, alpha, beta, gamma, coast);
  if (!s) return std::nullopt;
  return s->p;
}
/// runtime/ops/estimation.py:tracked_velocity. Its velocity (zero with no estimate).
inline Vec3 tracked_velocity(const std::optional<Vec3>& p, const Vec3& v, const Vec3& a,
                             const std::optional<Vec3>& z, bool is_new, double since, double dt, double latency,
                             double alpha, double beta, double gamma, double coast) {
  auto s = detail::track_step(p, v, a, z, is_new, since, dt, latency, alpha, beta, gamma, coast);
  return s ? s->v : Vec3(Vec3::Zero());
}
/// runtime/ops/estimation.py:tracked_acceleration. Its acceleration (zero with no estimate).
inline Vec3 tracked_acceleration(const std::optional<Vec3>& p, const Vec3& v, const Vec3& a,
                                 const std::optional<Vec3>& z, bool is_new, double since, double dt, double latency,
                                 double alpha, double beta, double gamma, double coast) {
  auto s = detail::track_step(p, v, a, z, is_new, since, dt, latency, alpha, beta, gamma, coast);
  return s ? s->a : Vec3(Vec3::Zero());
}

/// runtime/ops/estimation.py:tracked. One step of the filter as one value: what tracked_position,
/// tracked_velocity and tracked_acceleration give, the step computed once (the position none and
/// the others zero, with no estimate); the record {position, velocity, acceleration} of the spec.
struct Tracked {
  std::optional<Vec3> position;
  Vec3 velocity;
  Vec3 acceleration;
};
inline Tracked tracked(const std::optional<Vec3>& p, const Vec3& v, const Vec3& a, const std::optional<Vec3>& z,
                       bool is_new, double since, double dt, double latency, double alpha, double beta, double gamma,
                       double coast) {
  auto s = detail::track_step(p, v, a, z, is_new, since, dt, latency, alpha, beta, gamma, coast);
  if (!s) return Tracked{std::nullopt, Vec3(Vec3::Zero()), Vec3(Vec3::Zero())};
  return Tracked{s->p, s->v, s->a};
}

/// runtime/ops/estimation.py:plane_scale. The factor putting p (in C) on the plane z_0 = height
/// along its ray (camera: T[0 <- C]); none if it does not meet it in front (T[2, :3] @ p: numpy's ddot).
inline std::optional<double> plane_scale(const std::optional<Vec3>& p, const std::optional<Pose>& camera,
                                         double height) {
  if (!p || !detail::finite3(*p) || !camera) return std::nullopt;
  const Pose& T = *camera;
  if (!detail::finite_pose(T)) return std::nullopt;
  const double dz = blas::dot(3, T.data() + 8, 1, p->data(), 1);
  if (std::fabs(dz) <= 1e-12) return std::nullopt;
  const double s = (height - T(2, 3)) / dz;
  if (std::isfinite(s) && s > 0.0) return s;
  return std::nullopt;
}

/// runtime/ops/estimation.py:averaged. A running mean moved by weight toward each new sample.
inline double averaged(double mean, const std::optional<double>& sample, bool is_new, double weight) {
  if (!is_new || !sample || !std::isfinite(*sample)) return mean;
  if (!(mean > 0.0)) return *sample;
  return mean + weight * (*sample - mean);
}

/// runtime/ops/estimation.py:rescaled. p * s; none for a non-finite or non-positive s.
inline std::optional<Vec3> rescaled(const Vec3& p, double s) {
  if (!(std::isfinite(s) && s > 0.0)) return std::nullopt;
  return Vec3(p[0] * s, p[1] * s, p[2] * s);
}

// ------------------------------------------------------ runtime/ops/vision.py (the arithmetic)
/// The feature rows of runtime/values.py:FEATURE_COLUMNS (cx, cy, width, height, area, hu1..7).
using Features = Eigen::Matrix<double, Eigen::Dynamic, 12, Eigen::RowMajor>;
using Mat3R = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
namespace vision {
constexpr int CX = 0, CY = 1, AREA = 4, FEATURE_LENGTH = 12;
}

/// runtime/ops/vision.py:no_plane. zeros(4): no plane known.
inline VecX no_plane() { return VecX::Zero(4); }

/// runtime/ops/vision.py:select_ball_near. The candidate (rows F, camera matrix K) nearest to
/// where the prediction projects, within gate pixels; the first without one; none when not new.
inline std::optional<VecX> select_ball_near(const Features& F, const Mat3R& K, const std::optional<Vec3>& prediction,
                                            bool is_new, double gate) {
  if (!is_new) return std::nullopt;
  if (F.rows() == 0 || !finite(K) || K(2, 0) != 0.0 || K(2, 1) != 0.0 || K(2, 2) == 0.0) return std::nullopt;
  if (!prediction) return VecX(F.row(0).transpose());
  const Vec3& p = *prediction;
  if (!detail::finite3(p)) return std::nullopt;
  double q[3];
  blas::gemv(blas::ColMajor, blas::Trans, 3, 3, K.data(), 3, p.data(), 1, q);
  if (!(q[2] > 0.0)) return std::nullopt;
  const double u = q[0] / q[2], v = q[1] / q[2];
  VecX d(F.rows());
  for (Eigen::Index i = 0; i < F.rows(); ++i) d[i] = np::hypot(F(i, vision::CX) - u, F(i, vision::CY) - v);
  const Eigen::Index best = np::argmin(d);
  if (d[best] <= gate) return VecX(F.row(best).transpose());
  return std::nullopt;
}
/// The same on a record {F, K} (the spec's BallCandidates).
template <class Candidates>
inline std::optional<VecX> select_ball_near(const Candidates& c, const std::optional<Vec3>& prediction, bool is_new,
                                            double gate) {
  return select_ball_near(c.F, c.K, prediction, is_new, gate);
}

namespace detail {
/// vision.py:_solve_sin2_alpha. x = sin^2(alpha) in (0, k): Newton on the logarithm, bisection-safe.
inline double solve_sin2_alpha(double q, double k, double x0) {
  double lo = 0.0, hi = k;
  double x = (0.0 < x0 && x0 < k) ? x0 : py::div(q * py::pow(k, 1.5), 1.0 + q * py::sqrt(k));
  const double lq = py::log(q);
  for (int it = 0; it < 100; ++it) {
    const double r = py::log(x) + 0.5 * py::log1p(-x) - 1.5 * py::log(k - x) - lq;
    if (r > 0.0)
      hi = x;
    else
      lo = x;
    const double step = py::div(r, py::div(1.0, x) - py::div(0.5, 1.0 - x) + py::div(1.5, k - x));
    if (std::fabs(step) <= 1e-15 * x) return x;
    const double x_new = x - step;
    x = (lo < x_new && x_new < hi) ? x_new : 0.5 * (lo + hi);
  }
  return x;
}
struct Axis {
  Vec3 u;
  double sin_alpha;
};
/// vision.py:_sphere_axis. The ray through the sphere's centre and sin(alpha), or none (the
/// ray: np.linalg.solve, numpy's dgesv).
inline std::optional<Axis> sphere_axis(const VecX& f, const Mat3R& K) {
  const double pi = 3.141592653589793;
  if (f.size() < vision::AREA + 1)
    throw std::domain_error("K must be (3, 3) and feature a vector of 12");
  const double cx = f[vision::CX], cy = f[vision::CY], area = f[vision::AREA];
  if (!(finite(K) && std::isfinite(cx) && std::isfinite(cy) && std::isfinite(area))) return std::nullopt;
  if (K(2, 0) != 0.0 || K(2, 1) != 0.0 || K(2, 2) == 0.0)
    throw std::domain_error("K must have the form [[fx, s, cx], [a, fy, cy], [0, 0, k]] with k != 0");
  const double k22 = K(2, 2);
  const double scale = k22 * k22;
  if (scale == 0.0) return std::nullopt;
  const double k0011 = K(0, 0) * K(1, 1), k0110 = K(0, 1) * K(1, 0);
  const double det = py::div(std::fabs(k0011 - k0110), scale);
  if (det == 0.0 || !std::isfinite(det)) return std::nullopt;
  double a[9];  // K in Fortran order, as numpy linearises it
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) a[3 * j + i] = K(i, j);
  double ray[3] = {cx, cy, 1.0};
  if (blas::gesv_numpy(3, a, ray) > 0) throw LinAlgError("Singular matrix");
  if (!(std::isfinite(ray[0]) && std::isfinite(ray[1]) && std::isfinite(ray[2]) && ray[2] != 0.0)) return std::nullopt;
  const double mx = py::div(ray[0], ray[2]), my = py::div(ray[1], ray[2]);
  const double rho = py::hypot(mx, my);
  const double beta = py::atan(rho);
  const double q = area > 0.0 ? py::div(area, pi * det) : 0.0;
  double theta = beta, s = 0.0;
  if (q > 0.0) {
    double x = 0.0;
    const double c = py::div(rho, py::sqrt(1.0 + rho * rho));
    for (int it = 0; it < 50; ++it) {
      x = solve_sin2_alpha(q, py::pow2(py::cos(theta)), x);
      const double theta_new = 0.5 * (beta + py::asin(c * (1.0 - 2.0 * x)));
      const bool done = std::fabs(theta_new - theta) <= 1e-12;
      theta = theta_new, s = py::sqrt(x);
      if (done) break;
    }
  }
  if (rho > 0.0) {
    const double st = py::sin(theta);
    return Axis{Vec3(py::div(st * mx, rho), py::div(st * my, rho), py::cos(theta)), s};
  }
  return Axis{Vec3(0.0, 0.0, 1.0), s};
}
}  // namespace detail

/// runtime/ops/vision.py:ball_position. The ball's centre in the camera frame: the ray through
/// it met with the plane (n . p = d, |n| > 0), or at radius / sin(alpha) along it (no plane).
inline std::optional<Vec3> ball_position(const VecX& feature, const Mat3R& K, double radius, const VecX& plane) {
  if (plane.size() != 4) throw std::domain_error("plane must be a vector of 4");
  if (!finite(plane)) return std::nullopt;
  const auto axis = detail::sphere_axis(feature, K);
  if (!axis) return std::nullopt;
  const Vec3& u = axis->u;
  const double n_norm = std::sqrt(blas::dot(3, plane.data(), 1, plane.data(), 1));
  if (n_norm > 0.0) {
    const double n_u = py::div(blas::dot(3, plane.data(), 1, u.data(), 1), n_norm);
    const double d = py::div(plane[3], n_norm);
    if (std::fabs(n_u) <= 1e-12) return std::nullopt;
    const double t = py::div(d, n_u);
    if (!(std::isfinite(t) && t > 0.0)) return std::nullopt;
    return Vec3(t * u[0], t * u[1], t * u[2]);
  }
  if (!(std::isfinite(radius) && radius > 0.0 && axis->sin_alpha > 0.0)) return std::nullopt;
  const double k = py::div(radius, axis->sin_alpha);
  return Vec3(k * u[0], k * u[1], k * u[2]);
}

}  // namespace ops
}  // namespace easpec
