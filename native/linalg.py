"""The BLAS and LAPACK routines the Python twins end in, found in this process for the C++ ops.

numpy's products (``a @ b``, ``np.dot``, ``np.linalg.norm``) call the CBLAS of the OpenBLAS its
wheel bundles (numpy.libs/libscipy_openblas64_*: 64-bit integers, symbols ``scipy_cblas_*64_``);
the inverse kinematics' solve is scipy.linalg.lapack's dgesv, whose pointer scipy exports in
``scipy.linalg.cython_lapack``. Given the same routines with the same arguments, the C++ ops give
the twins' bits; where they are not found (another numpy build), the C++ ops use plain loops and
Eigen's LU and agree to about 1e-15 instead.
"""
from __future__ import annotations

import ctypes
import glob
import os

#: the CBLAS routines, in the order the module's set_blas takes them (then dgesv)
CBLAS = ("dgemm", "dgemv", "dsyrk", "ddot")
#: symbol spellings of an ILP64 CBLAS (numpy >= 2 wheels: scipy-openblas64)
_SPELLINGS = ("scipy_cblas_{}64_", "cblas_{}64_")


def _mapped_openblas() -> list[str]:
    """The OpenBLAS libraries mapped in this process that numpy's wheel ships, best first."""
    import numpy as np

    libs = os.path.realpath(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs"))
    found: list[str] = []
    try:
        with open("/proc/self/maps") as maps:
            for line in maps:
                path = line.split()[-1] if "/" in line else ""
                if "openblas" in os.path.basename(path) and path not in found:
                    found.append(path)
    except OSError:
        pass
    found.sort(key=lambda p: not os.path.realpath(p).startswith(libs))
    return found + sorted(glob.glob(os.path.join(libs, "*openblas*")))


def _cblas(path: str) -> dict[str, int] | None:
    try:
        lib = ctypes.CDLL(path)
    except OSError:
        return None
    for spelling in _SPELLINGS:
        try:
            return {name: ctypes.cast(getattr(lib, spelling.format(name)), ctypes.c_void_p).value or 0
                    for name in CBLAS}
        except AttributeError:
            continue
    return None


def _dgesv() -> int | None:
    """The address of the dgesv scipy.linalg.lapack.dgesv runs (cython_lapack's capsule)."""
    try:
        from scipy.linalg import cython_lapack
    except ImportError:
        return None
    capsule = cython_lapack.__pyx_capi__.get("dgesv")
    if capsule is None:
        return None
    get_name = ctypes.pythonapi.PyCapsule_GetName
    get_name.restype, get_name.argtypes = ctypes.c_char_p, [ctypes.py_object]
    get_pointer = ctypes.pythonapi.PyCapsule_GetPointer
    get_pointer.restype, get_pointer.argtypes = ctypes.c_void_p, [ctypes.py_object, ctypes.c_char_p]
    return get_pointer(capsule, get_name(capsule)) or None


def _numpy_dgesv() -> int | None:
    """The address of the dgesv np.linalg.solve runs: the ILP64 Fortran one of numpy's OpenBLAS."""
    for path in _mapped_openblas():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_dgesv_64_", "dgesv_64_"):
            f = getattr(lib, name, None)
            if f is not None:
                return ctypes.cast(f, ctypes.c_void_p).value or None
    return None


def routines() -> tuple[dict[str, int] | None, str]:
    """The addresses (dgemm, dgemv, dsyrk, ddot, dgesv) and where they come from, or None and why
    not."""
    dgesv = _dgesv()
    if dgesv is None:
        return None, "scipy.linalg.cython_lapack has no dgesv"
    for path in _mapped_openblas():
        found = _cblas(path)
        if found and all(found.values()):
            return {**found, "dgesv": dgesv}, f"numpy's CBLAS in {os.path.basename(path)}, scipy's dgesv"
    return None, "numpy's bundled ILP64 OpenBLAS (scipy_cblas_*64_) is not loaded"


def wire(module) -> str:
    """Give ``module`` (the compiled easpec.native module) the twins' routines if they are here;
    returns a sentence saying which it uses. EASPEC_NATIVE_BLAS=0 keeps the plain loops."""
    if os.environ.get("EASPEC_NATIVE_BLAS", "1") == "0":
        module.reset_blas()
        return "plain loops and Eigen's LU (EASPEC_NATIVE_BLAS=0)"
    found, where = routines()
    if found is None:
        module.reset_blas()
        return f"plain loops and Eigen's LU ({where})"
    module.set_blas(found["dgemm"], found["dgemv"], found["dsyrk"], found["ddot"], found["dgesv"])
    if hasattr(module, "set_lapack64"):  # np.linalg.solve's own dgesv (numpy's ILP64 OpenBLAS)
        dgesv64 = _numpy_dgesv()
        module.set_lapack64(dgesv64 or 0)
        if dgesv64:
            where += ", numpy's dgesv"
    return where
