"""Build easpec's native module: find the C++ compiler and the headers the pip packages ship, compile,
and cache the result by content.

The module is three compilation units, each compiled once and kept by its own content hash (a change
of ops.hpp recompiles the bindings, not nanobind's core or the Boost.Serialization reader, which
takes as long as the rest): nanobind's ``nb_combined.cpp``, ``model_io.cpp`` and ``bindings.cpp``.
The linked module lives in ``<cache>/<hash>/``, the hash being that of the C++ sources, the compiler
and its version, the flags, the Python ABI and the versions of the packages whose headers are
compiled in (pin, cmeel-eigen, cmeel-boost, nanobind). ``<cache>`` is ``$EASPEC_NATIVE_CACHE``, else
``~/.cache/easpec/native`` (``$XDG_CACHE_HOME`` honoured). ``$EASPEC_CXX`` names the compiler
(default: ``$CXX``, then g++, c++, clang++). Builds run one compiler at a time, with ``-O2``.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import importlib.metadata
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
INCLUDE = HERE / "include"
MODULE = "_easpec_native"
INSTALL = "pip install 'easpec[native]'"
#: what the bindings' object depends on, and what the model reader's does
SOURCES = ("include/easpec/ops.hpp", "include/easpec/model_io.hpp", "bindings.cpp", "model_io.cpp")
MODEL_IO_SOURCES = ("include/easpec/model_io.hpp", "model_io.cpp")
#: -ffp-contract=off: no fused multiply-add the Python twins do not do (docs/native.md)
FLAGS = ("-std=c++17", "-O2", "-fPIC", "-fvisibility=hidden", "-ffp-contract=off", "-DNDEBUG")
NANOBIND_FLAGS = ("-DNB_COMPACT_ASSERTIONS", "-fno-strict-aliasing", "-ffunction-sections", "-fdata-sections")
#: Pinocchio's headers need the Boost limits its CMake config sets (pinocchio::pinocchio_headers), or
#: Boost.Variant fails to compile; the template instantiations come from libpinocchio_default
#: (pinocchio::pinocchio_default), the code the Python binding runs too. Used when the config
#: cannot be read.
PINOCCHIO_DEFINES = ("BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
                     "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12")
INSTANTIATION_DEFINE = "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION"
LIBRARIES = ("pinocchio_default", "boost_serialization")
DISTRIBUTIONS = ("pin", "cmeel-eigen", "cmeel-boost", "nanobind")


class BuildError(RuntimeError):
    """The native module cannot be built here; the message names what to install."""


@dataclass(frozen=True)
class Toolchain:
    """Everything a build needs, found on this machine."""

    cxx: str
    cxx_version: str
    prefix: Path  # the cmeel prefix of the pin wheel: include/pinocchio, include/eigen3, lib/
    nanobind: Path  # nanobind's package directory: include/, src/, ext/robin_map/
    python_include: Path
    ext_suffix: str
    defines: tuple[str, ...]
    versions: tuple[tuple[str, str], ...]

    def includes(self) -> list[str]:
        dirs = [self.prefix / "include", self.prefix / "include" / "eigen3", self.python_include,
                self.nanobind / "include", self.nanobind / "ext" / "robin_map" / "include"]
        return ["-I" + str(INCLUDE)] + [a for d in dirs for a in ("-isystem", str(d))]


# ---------------------------------------------------------------------- finding the toolchain
def find_compiler() -> str:
    """The C++ compiler: $EASPEC_CXX (which must be one), else $CXX, g++, c++, clang++."""
    wanted = os.environ.get("EASPEC_CXX")
    if wanted:
        found = shutil.which(wanted)
        if found is None:
            raise BuildError(f"easpec.native: EASPEC_CXX={wanted} is not an executable C++ compiler; install g++ "
                             "(e.g. apt-get install g++) or set EASPEC_CXX to a compiler")
        return found
    for name in (os.environ.get("CXX"), "g++", "c++", "clang++"):
        found = shutil.which(name) if name else None
        if found is not None:
            return found
    raise BuildError("easpec.native: no C++ compiler found (tried $CXX, g++, c++, clang++): install g++ "
                     "(e.g. apt-get install g++) or set EASPEC_CXX to a compiler")


def compiler_version(cxx: str) -> str:
    try:
        out = subprocess.run([cxx, "--version"], capture_output=True, text=True, timeout=30, check=True)
    except (OSError, subprocess.SubprocessError) as exc:
        raise BuildError(f"easpec.native: the C++ compiler {cxx} does not run ({exc}); install g++ "
                         "(e.g. apt-get install g++) or set EASPEC_CXX to a working compiler") from None
    return out.stdout.strip().splitlines()[0] if out.stdout.strip() else cxx


def _package_dir(name: str) -> Path | None:
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        return None
    return Path(spec.origin).resolve().parent


def find_prefix() -> Path:
    """The cmeel prefix of the pin wheel (Pinocchio's and Boost's headers and libraries), with Eigen's
    headers from cmeel-eigen."""
    pin_dir = _package_dir("pinocchio")
    # .../cmeel.prefix/lib/python3.X/site-packages/pinocchio/__init__.py
    prefix = pin_dir.parents[3] if pin_dir is not None and len(pin_dir.parents) > 3 else None
    if prefix is None or not (prefix / "include" / "pinocchio" / "config.hpp").is_file():
        raise BuildError(f"easpec.native: Pinocchio's C++ headers (pinocchio/config.hpp) are not installed: "
                         f"{INSTALL} (the pin wheel ships them)")
    if not (prefix / "include" / "eigen3" / "Eigen" / "Core").is_file():
        raise BuildError(f"easpec.native: Eigen's headers (eigen3/Eigen/Core) are not installed: {INSTALL} "
                         "(they come with cmeel-eigen)")
    for lib in LIBRARIES:
        if not (prefix / "lib" / f"lib{lib}.so").exists():
            raise BuildError(f"easpec.native: lib{lib}.so is not in {prefix / 'lib'}: {INSTALL} "
                             "(pin and cmeel-boost ship it)")
    return prefix


def find_nanobind() -> Path:
    root = _package_dir("nanobind")
    if root is None or not (root / "src" / "nb_combined.cpp").is_file():
        raise BuildError(f"easpec.native: the binding library nanobind is not installed: {INSTALL}")
    return root


def find_python_include() -> Path:
    include = Path(sysconfig.get_paths()["include"])
    if not (include / "Python.h").is_file():
        raise BuildError(f"easpec.native: Python's C headers (Python.h) are not in {include}: install the "
                         "Python development headers (e.g. apt-get install python3-dev)")
    return include


def pinocchio_defines(prefix: Path) -> tuple[str, ...]:
    """The compile definitions of pinocchio::pinocchio_headers, read from Pinocchio's CMake config,
    and the one that links its template instantiations."""
    targets = prefix / "lib" / "cmake" / "pinocchio" / "pinocchioTargets.cmake"
    found: tuple[str, ...] = ()
    with contextlib.suppress(OSError):
        text = targets.read_text()
        block = re.search(r"set_target_properties\(pinocchio::pinocchio_headers PROPERTIES(.*?)\)", text, re.S)
        defs = re.search(r'INTERFACE_COMPILE_DEFINITIONS "([^"]*)"', block.group(1)) if block else None
        if defs:
            found = tuple(d for d in defs.group(1).split(";") if d and "$<" not in d)
    return (found or PINOCCHIO_DEFINES) + (INSTANTIATION_DEFINE,)


def _versions() -> tuple[tuple[str, str], ...]:
    out = []
    for dist in DISTRIBUTIONS:
        try:
            out.append((dist, importlib.metadata.version(dist)))
        except importlib.metadata.PackageNotFoundError:
            out.append((dist, "?"))
    return tuple(out)


def toolchain() -> Toolchain:
    """Find the compiler, the headers and libraries; BuildError naming what to install if one is
    missing."""
    cxx = find_compiler()
    prefix = find_prefix()
    return Toolchain(cxx=cxx, cxx_version=compiler_version(cxx), prefix=prefix, nanobind=find_nanobind(),
                     python_include=find_python_include(), ext_suffix=sysconfig.get_config_var("EXT_SUFFIX"),
                     defines=pinocchio_defines(prefix), versions=_versions())


# ---------------------------------------------------------------------- content hashes
def digest(*parts: str | bytes) -> str:
    h = hashlib.sha256()
    for p in parts:
        data = p.encode() if isinstance(p, str) else p
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()[:20]


def _sources(names: tuple[str, ...]) -> list[bytes]:
    return [name.encode() + b"\0" + (HERE / name).read_bytes() for name in names]


def _common(tc: Toolchain) -> list[str]:
    """What every object depends on: the compiler, the flags, the Python ABI, the packages' versions."""
    return [tc.cxx, tc.cxx_version, " ".join(FLAGS), " ".join(tc.defines), tc.ext_suffix,
            sys.implementation.cache_tag, repr(tc.versions)]


def keys(tc: Toolchain) -> dict[str, str]:
    """The content hash of each object and of the linked module."""
    common = _common(tc)
    out = {"nanobind": digest("nanobind", *common, " ".join(NANOBIND_FLAGS)),
           "model_io": digest("model_io", *common, *_sources(MODEL_IO_SOURCES)),
           "bindings": digest("bindings", *common, *_sources(SOURCES))}
    out["module"] = digest("module", *out.values(), " ".join(LIBRARIES))
    return out


def cache_root() -> Path:
    explicit = os.environ.get("EASPEC_NATIVE_CACHE")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "easpec" / "native"


def module_path(tc: Toolchain, root: Path | None = None) -> Path:
    return (root or cache_root()) / keys(tc)["module"] / (MODULE + tc.ext_suffix)


# ---------------------------------------------------------------------- compiling
def _say(message: str) -> None:
    print(f"easpec.native: {message}", file=sys.stderr, flush=True)


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-40:])
        raise BuildError(f"easpec.native: compiling {what} failed:\n{' '.join(cmd)}\n{tail}")


def _object(tc: Toolchain, root: Path, key: str, source: Path, extra: tuple[str, ...], step: str) -> Path:
    """The object file of ``source``, compiled unless the cache has it."""
    obj = root / "objects" / f"{source.stem}-{key}.o"
    if obj.is_file():
        return obj
    obj.parent.mkdir(parents=True, exist_ok=True)
    _say(f"{step} compiling {source.name} ...")
    start = time.perf_counter()
    tmp = obj.with_suffix(f".{os.getpid()}.tmp")
    defines = [f"-D{d}" for d in tc.defines]
    _run([tc.cxx, *FLAGS, *extra, *defines, *tc.includes(), "-c", str(source), "-o", str(tmp)], source.name)
    os.replace(tmp, obj)
    _say(f"{step} {source.name} compiled in {time.perf_counter() - start:.1f} s")
    return obj


def _link(tc: Toolchain, objects: list[Path], target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    lib = tc.prefix / "lib"
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    _run([tc.cxx, "-shared", "-Wl,--gc-sections", "-Wl,-s", *map(str, objects), f"-L{lib}",
          *[f"-l{name}" for name in LIBRARIES], f"-Wl,-rpath,{lib}", "-o", str(tmp)], "the module (linking)")
    os.replace(tmp, target)


@contextlib.contextmanager
def _locked(root: Path):
    """One build at a time per cache (other processes wait, then find the module built)."""
    root.mkdir(parents=True, exist_ok=True)
    with open(root / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def build(root: Path | None = None) -> Path:
    """The path of the compiled module, building it first if the cache does not have it (progress on
    stderr: a cold build takes about a minute). Raises BuildError naming what to install."""
    tc = toolchain()
    root = root or cache_root()
    target = module_path(tc, root)
    if target.is_file():
        return target
    return _built(tc, root, target, keys(tc)["bindings"], HERE / "bindings.cpp", "the native module")


def _built(tc: Toolchain, root: Path, target: Path, key: str, source: Path, what: str) -> Path:
    """``target`` linked from nanobind's core, the model reader and ``source`` (its object keyed
    ``key``), each object compiled unless the cache has it; one build at a time per cache."""
    with _locked(root):
        if target.is_file():
            return target
        _say(f"building {what} with {tc.cxx_version} (cache {root}) ...")
        start = time.perf_counter()
        k = keys(tc)
        nb_src = tc.nanobind / "src" / "nb_combined.cpp"
        objects = [_object(tc, root, k["nanobind"], nb_src, NANOBIND_FLAGS, "[1/3]"),
                   _object(tc, root, k["model_io"], HERE / "model_io.cpp", (), "[2/3]"),
                   _object(tc, root, key, source, (), "[3/3]")]
        _link(tc, objects, target)
        _say(f"built {target} in {time.perf_counter() - start:.1f} s")
    return target


#: what a generated step module's object depends on besides its own text
GENERATED_SOURCES = ("include/easpec/ops.hpp", "include/easpec/model_io.hpp", "include/easpec/step.hpp",
                     "include/easpec/frames.hpp", "include/easpec/generated.hpp")


def build_generated(source: Path, module: str, root: Path | None = None) -> Path:
    """The compiled module ``module`` of a translation unit ``spec-compile --target cpp`` wrote,
    built unless the cache has it (keyed by its text, the headers it includes and the toolchain);
    nanobind's core and the model reader are the objects the native module uses, compiled once."""
    tc = toolchain()
    root = root or cache_root()
    k = keys(tc)
    own = digest("generated", *_common(tc), source.read_bytes(), *_sources(GENERATED_SOURCES))
    target = root / digest("generated-module", own, k["nanobind"], k["model_io"], " ".join(LIBRARIES)) / \
        (module + tc.ext_suffix)
    if target.is_file():
        return target
    return _built(tc, root, target, own, source, source.name)


# ---------------------------------------------------------------------- a C++ program hosting an agent
#: what a program including a generated host (AGENT_agent.hpp) depends on besides its own text
HOST_SOURCES = ("include/easpec/ops.hpp", "include/easpec/model_io.hpp", "include/easpec/step.hpp",
                "include/easpec/frames.hpp", "include/easpec/host.hpp")
#: a program is no shared object: no -fPIC, no hidden symbols; the same arithmetic flags
PROGRAM_FLAGS = tuple(f for f in FLAGS if f not in ("-fPIC", "-fvisibility=hidden"))


def program_command(tc: Toolchain, sources: list[Path], output: Path, includes: tuple[Path, ...] = ()) -> list[str]:
    """The compiler's command line for a C++ program on the generated host and the native
    operations (no Python, no nanobind): easpec's headers, Pinocchio's, Eigen's and Boost's, the
    Boost defines Pinocchio needs, its libraries and their rpath."""
    lib = tc.prefix / "lib"
    dirs = [tc.prefix / "include", tc.prefix / "include" / "eigen3"]
    return [tc.cxx, *PROGRAM_FLAGS, *[f"-D{d}" for d in tc.defines], "-I" + str(INCLUDE),
            *["-I" + str(d) for d in includes], *[a for d in dirs for a in ("-isystem", str(d))],
            *map(str, sources), f"-L{lib}", *[f"-l{name}" for name in LIBRARIES], f"-Wl,-rpath,{lib}",
            "-o", str(output)]


def build_program(source: Path, includes: tuple[Path, ...] = (), root: Path | None = None) -> Path:
    """The executable of a C++ program ``source`` that includes a generated host (the headers in
    ``includes``, e.g. spec-compile's output folder), built unless the cache has it (keyed by its
    text, those headers, easpec's and the toolchain); the model reader is the native module's
    object, compiled once."""
    tc = toolchain()
    root = root or cache_root()
    headers = sorted(p for d in includes for p in Path(d).glob("*.hpp"))
    own = digest("program", *_common(tc), " ".join(PROGRAM_FLAGS), source.read_bytes(),
                 *(h.name.encode() + b"\0" + h.read_bytes() for h in headers), *_sources(HOST_SOURCES))
    target = root / "programs" / own / source.stem
    if target.is_file():
        return target
    with _locked(root):
        if not target.is_file():
            model_io = _object(tc, root, keys(tc)["model_io"], HERE / "model_io.cpp", (), "[1/2]")
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
            _say(f"[2/2] compiling and linking {source.name} ...")
            start = time.perf_counter()
            _run(program_command(tc, [source, model_io], tmp, tuple(includes)), source.name)
            os.replace(tmp, target)
            _say(f"built {target} in {time.perf_counter() - start:.1f} s")
    return target
