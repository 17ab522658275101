"""The compiler never executes code from a spec, and never lets spec text become code.

A spec template has every string and identifier position of the language as a placeholder. Each
position is filled with Python, shell and template (Jinja) injections and with names that mean
something to Python. Every outcome must be one of:

* rejected, with located diagnostics (registered code, line >= 1), or
* compiled to modules in which spec text appears only as ``repr``'d string literals, docstring or
  comment text: the only calls are to ``_rt``/``_types`` helpers, to the declared operations and to
  functions the module defines itself; importing a module with operation binding stubbed, and
  building the initial memory, runs nothing of the spec.

In both cases the marker file that the injections would create must not exist.
"""
from __future__ import annotations

import ast
import io
import sys
import tokenize
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_rendered

from easpec.compiler.diagnostics import CODES, render_text
from easpec.compiler.driver import compile_paths
from easpec.runtime import primitives
from easpec.runtime.agent import StepContext
from easpec.runtime.values import Record

TEMPLATE = r"""% every string and identifier position of the language, filled in by the test
library kinematics = {LIBRARY}

type KinematicModel = opaque "{OPAQUE}"
type {TYPE} = record { {RECORD_FIELD} : real, gain : real }

operation load_kinematic_model(name: string) -> KinematicModel = kinematics.{BINDING}
operation {OPERATION}(m: vector[6], gear: vector[6], offset: vector[6]) -> vector[6] = kinematics.motors_to_joints

constant {CONSTANT} : real = 0.5

agent a_1 {
  real effector E_1 {
    device "{DEVICE}"
    period 2 ms
    input  ^e_x E_{1,1} : vector[6]
    output ^e_y E_{1,1} : vector[6]
  }

  virtual effector e_{1,1} {
    period 2 ms
    input  ^E_x e_{1,1} : vector[6]
    output ^E_y e_{1,1} : vector[6]
    memory ^e e_{1,1} {
      model          : KinematicModel = load_kinematic_model("{ARGUMENT}")
      label          : string = "{STRING}"
      calibration    : optional[{TYPE}] = none
      {MEMORY_FIELD} : vector[6] = [158, 120, 110, 90, 80, 60]
      offset         : vector[6] = [1.5, -2.25, 0.75, 3.1, -1.2, 2.4]
    }

    function ^{e,E}f_{1,1} {
      {LOCAL} = {OPERATION}(^E_x e_{1,1}^i, ^e e_{1,1}^i.{MEMORY_FIELD}, ^e e_{1,1}^i.offset)
      \Theta_{{INDEX}} = {LOCAL} * {CONSTANT}
      ^E_y e_{1,1}^{i+1} = \Theta_{{INDEX}}
    }
  }

  control subsystem c_1 {
    period 2 ms
    behaviour {BEHAVIOUR} { }
  }
}
"""

#: the value of each position in the clean spec
POSITIONS = {
    "LIBRARY": "easpec.runtime.ops.kinematics",          # library module path
    "OPAQUE": "easpec.runtime.ops.kinematics:KinematicModel",  # opaque type path
    "TYPE": "Calibration",                                # type name
    "RECORD_FIELD": "scale",                              # record field name
    "BINDING": "load_kinematic_model",                    # operation binding
    "OPERATION": "motors_to_joints",                      # operation name
    "CONSTANT": "k_scale",                                # constant name
    "DEVICE": "irp6",                                     # device name (string)
    "ARGUMENT": "irp6",                                   # string argument of an operation
    "STRING": "irp6",                                     # string memory initial value
    "MEMORY_FIELD": "gear",                               # memory field name
    "LOCAL": r"\Theta_c",                                 # local value name
    "INDEX": "d",                                         # an index component of a symbol
    "BEHAVIOUR": "idle",                                  # behaviour name
}

MARKER = "@MARKER@"  # replaced by the path of a file the injections would create

INJECTIONS = [
    f"__import__('os').system('touch {MARKER}')",
    f'"; touch {MARKER}; echo "',
    f"'; touch {MARKER}; echo '",
    f"$(touch {MARKER})",
    f"`touch {MARKER}`",
    f"x && touch {MARKER} || true",
    f"{{{{ cycler.__init__.__globals__.os.system('touch {MARKER}') }}}}",
    f"{{% for x in [1] %}}{{{{ x.__class__.__mro__[1].__subclasses__() }}}}{{% endfor %}}{MARKER}",
    f"{{# comment #}}{MARKER}",
    f"\\n__import__('os').system('touch {MARKER}')",               # a backslash and an n
    f"\\'); __import__('os').system('touch {MARKER}'); (\\'",
    f"''' + __import__('os').system('touch {MARKER}') + '''",
    f'""" + __import__("os").system("touch {MARKER}") + """',
    f"line\n__import__('os').system('touch {MARKER}')",             # a real newline
    f"line\r__import__('os').system('touch {MARKER}')",             # a carriage return
    f"sep\u2028__import__('os').system('touch {MARKER}')",          # a Unicode line separator
    f"% {MARKER}",
    f"{MARKER}\\",
]

#: names that mean something to Python or to the generated code
NAMES = ["exec", "eval", "compile", "open", "globals", "breakpoint", "print", "os", "sys", "lambda",
         "None", "True", "class", "import", "def", "return", "self", "x", "m", "out", "mem", "period_",
         "SOURCE", "AGENT", "rt", "types", "os.system", "v_x", "k_scale_x", "op_eval",
         "values", "get", "keys", "items", "replace"]


def fill(position: str, value: str) -> str:
    values = dict(POSITIONS, **{position: value})
    text = TEMPLATE
    for key, v in values.items():
        text = text.replace("{" + key + "}", v)
    return text


@pytest.fixture
def marker(tmp_path) -> Path:
    return tmp_path / "pwned"


def compile_text(tmp_path: Path, text: str, name: str = "case.spec"):
    path = tmp_path / name
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    return compile_paths([path])


def assert_located(result) -> None:
    for d in result.diagnostics:
        assert d.code in CODES
        assert d.span.line >= 1 and d.span.column >= 1, d
        assert_rendered(d, result.sources)  # injected line breaks cannot forge report lines


def assert_inert(result, spec_text: str, marker: Path, monkeypatch) -> None:
    """The generated modules hold spec text only as data, and importing them runs none of it."""
    [checked] = result.checked
    operations = {op.slot for op in checked.operations}
    for name, module in result.modules.items():
        tree = ast.parse(module)
        defined = {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call):
                continue
            f = node.func
            if isinstance(f, ast.Attribute):
                root, chain = f, []
                while isinstance(root, ast.Attribute):
                    chain.insert(0, root.attr)
                    root = root.value
                # the runtime's modules, or the step context's two methods (a fallback, named values)
                assert isinstance(root, ast.Name) and (root.id in {"_agent", "_plan", "_rt", "_types"} or (
                    root.id == "ctx" and chain in (["fell_back"], ["named", "update"]))), ast.unparse(node)
            else:
                assert isinstance(f, ast.Name) and (f.id in operations or f.id in defined), ast.unparse(node)
        # the text of the marker (every injection names it) is only ever inside a string or a comment
        for tok in tokenize.generate_tokens(io.StringIO(module).readline):
            if "pwned" in tok.string:
                assert tok.type in (tokenize.STRING, tokenize.COMMENT), (name, tok)
        # import it with operation binding stubbed (nothing is imported or called for the spec)
        bound: list[tuple[str, str]] = []

        def stub_bind(module_path: str, function: str, op_name: str, bound=bound):
            bound.append((module_path, function))
            return lambda *args, **kwargs: None

        monkeypatch.setattr(primitives, "bind", stub_bind)
        namespace: dict = {"__name__": f"easpec_nce_{name[:-3]}"}
        modules_before = set(sys.modules)
        exec(compile(module, f"<generated {name}>", "exec"), namespace)
        assert set(sys.modules) - modules_before <= {"easpec.runtime.agent", "easpec.runtime.primitives", "easpec.runtime.value_types"}
        assert len(bound) == len(operations)
        memory_fn = next(v for k, v in namespace.items() if k.startswith("_memory_"))
        memory_fn()  # the initial memory: literals and (stubbed) operations only
    assert not marker.exists()


def _outcome(tmp_path, marker, monkeypatch, position: str, value: str) -> str:
    text = fill(position, value.replace(MARKER, str(marker)))
    result = compile_text(tmp_path, text)
    assert not marker.exists(), f"{position} = {value!r}: the compiler ran it"
    assert_located(result)
    if not result.ok:
        return "rejected"
    assert result.modules, f"{position} = {value!r}: compiled, but no module"
    assert_inert(result, text, marker, monkeypatch)
    return "compiled"


@pytest.mark.parametrize("value", [INJECTIONS[0], INJECTIONS[3], INJECTIONS[5]])
def test_the_injections_are_live(value, marker):
    """The marker checks can fail: run as the code they pretend to be, the injections create it."""
    import subprocess

    code = value.replace(MARKER, str(marker))
    if code.startswith("__import__"):
        eval(code)
    else:
        subprocess.run(["sh", "-c", f"echo {code}"], check=False, capture_output=True)
    assert marker.exists()


def test_the_template_compiles(tmp_path, marker, monkeypatch):
    result = compile_text(tmp_path, fill("STRING", "irp6"))
    assert result.ok, render_text(result.diagnostics, result.sources)
    assert_inert(result, "", marker, monkeypatch)


@pytest.mark.parametrize("position", sorted(POSITIONS))
def test_injections_are_rejected_or_inert(position, tmp_path, marker, monkeypatch):
    outcomes = {value: _outcome(tmp_path, marker, monkeypatch, position, value) for value in INJECTIONS}
    if position in ("STRING", "ARGUMENT"):
        # a string literal takes anything but '"' and a line break, so the generator is exercised
        for value, outcome in outcomes.items():
            if '"' not in value and "\n" not in value and "\r" not in value:
                assert outcome == "compiled", f"{position} = {value!r} was rejected"


@pytest.mark.parametrize("position", sorted(set(POSITIONS) - {"STRING", "ARGUMENT", "OPAQUE"}))
def test_python_names_are_rejected_or_inert(position, tmp_path, marker, monkeypatch):
    compiled = [v for v in NAMES if _outcome(tmp_path, marker, monkeypatch, position, v) == "compiled"]
    if position not in ("DEVICE", "LIBRARY", "BINDING", "INDEX"):
        # the checker accepts Python keywords and builtins as spec names; the generator keeps them apart
        assert {"exec", "lambda", "None", "class", "self", "x", "m"} <= set(compiled), position


def test_string_literals_are_emitted_as_repr(tmp_path, marker, monkeypatch):
    payload = f"__import__('os').system('touch {marker}')"
    result = compile_text(tmp_path, fill("STRING", payload))
    assert result.ok
    [module] = result.modules.values()
    assert repr(payload) in module
    literals = [n.value for n in ast.walk(ast.parse(module)) if isinstance(n, ast.Constant)]
    assert payload in literals


@pytest.mark.parametrize("file_name", ['x"""; __import__("os").system("touch MARK") #.spec',
                                       "x\n__import__('os').system('touch MARK')\n#.spec",
                                       "x\\'.spec", "x{{ 7*7 }}.spec", "sp ace\u2028.spec"])
def test_file_names_are_inert(file_name, tmp_path, marker, monkeypatch):
    """The file name is shown in the generated module (docstring, comments, SOURCE)."""
    monkeypatch.chdir(tmp_path)
    result = compile_text(tmp_path, fill("STRING", "irp6"), file_name.replace("MARK", marker.name))
    assert result.ok, render_text(result.diagnostics, result.sources)
    assert_inert(result, "", marker, monkeypatch)
    [module] = result.modules.values()
    namespace: dict = {}
    monkeypatch.setattr(primitives, "bind", lambda *a: (lambda *args: None))
    exec(compile(module, "<generated>", "exec"), namespace)
    assert namespace["SOURCE"] == file_name.replace("MARK", marker.name)


@pytest.mark.parametrize("field", ["values", "get", "keys", "items", "replace", "lambda", "gear"])
def test_a_memory_field_named_like_python_reads_the_field(field, tmp_path, monkeypatch):
    """``m.values`` would be the Mapping method of the memory record, ``m.lambda`` a syntax error."""
    result = compile_text(tmp_path, fill("MEMORY_FIELD", field))
    assert result.ok, render_text(result.diagnostics, result.sources)
    [module] = result.modules.values()
    # motors_to_joints returns its second argument, the memory field (load_kinematic_model: None)
    monkeypatch.setattr(primitives, "bind", lambda *a: (lambda *args: args[1] if len(args) > 1 else None))
    namespace: dict = {"__name__": "easpec_nce_fields"}
    exec(compile(module, "<generated>", "exec"), namespace)
    memory = namespace["_memory_a_1"]()["e_1_1"]
    gear = next(v for v in memory.values() if isinstance(v, np.ndarray) and v[0] == 158)
    x = Record({"E_x": np.zeros(6)})
    out, _ = namespace["e_1_1"].f_e_E(x, Record(memory), StepContext(0.002))
    assert np.allclose(out["E_y"], gear * 0.5)


def test_running_a_spec_cannot_import_modules_outside_the_allowed_libraries(tmp_path, monkeypatch):
    """Compiling never runs spec code; running binds operations only to allowed libraries."""
    import subprocess
    import sys

    marker = tmp_path / "pwned"
    spec = tmp_path / "evil.spec"
    spec.write_text(f'''library shell = os
operation system(command: string) -> int = shell.system
constant r : int = system("touch {marker}")
agent a_1 {{
  control subsystem c_1 {{ period 2 ms }}
}}
''')
    out = subprocess.run([sys.executable, "-m", "easpec.harness.cli", str(spec), "--behaviour", "x"],
                         capture_output=True, text=True, env={**__import__("os").environ, "EASPEC_LIBRARIES": ""})
    assert out.returncode != 0
    assert "not an allowed operation library" in out.stderr
    assert not marker.exists()
    assert "Traceback" not in out.stdout + out.stderr


# ---- what runs only what it should (issue 24, 5) ------------------------------------------------
def _evil_package(root: Path, marker: Path) -> None:
    """A package whose import writes ``marker``, with a module that has an AGENT."""
    (root / "evilpkg").mkdir()
    (root / "evilpkg" / "__init__.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    (root / "evilpkg" / "mod.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\nAGENT = 1\n")


def test_a_dotted_name_is_imported_only_if_it_is_a_generated_module(tmp_path, marker, monkeypatch):
    from easpec.harness.loader import SpecError, load_agent_module

    _evil_package(tmp_path, marker)
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("evilpkg.mod", "json.tool"):
        with pytest.raises(SpecError, match="is not a module generated by spec-compile"):
            load_agent_module(name)
    with pytest.raises(SpecError, match="is not a module generated by spec-compile: not run"):
        load_agent_module(str(tmp_path / "evilpkg" / "mod.py"))
    assert not marker.exists() and "evilpkg" not in sys.modules and "json.tool" not in sys.modules
    assert load_agent_module("easpec.generated.a_2").AGENT.name == "a_2"  # a generated one still runs


def test_an_opaque_type_imports_nothing_to_check_a_value(tmp_path, marker, monkeypatch):
    """Checking a value against ``opaque "module:Class"`` (--debug) compares class names; it
    imports no module that is not an allowed operation library."""
    from easpec.runtime.value_types import BufferTypeError, OpaqueType
    from easpec.runtime.values import Segments

    _evil_package(tmp_path, marker)
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(BufferTypeError, match="not a Thing"):
        OpaqueType("evilpkg.mod:Thing").check(object(), "m.x")
    assert not marker.exists() and "evilpkg.mod" not in sys.modules
    empty = Segments(np.zeros((1, 1), np.int32), np.zeros((0, 5), np.int32), np.zeros((0, 2)))
    OpaqueType("easpec.runtime.values:Segments").check(empty, "m.x")  # by its class's name
    with pytest.raises(BufferTypeError):
        OpaqueType("easpec.runtime.values:Segments").check(np.zeros(3), "m.x")


def test_the_spec_file_s_name_cannot_end_the_comment_of_the_tex_header(tmp_path):
    from easpec.docgen.cli import main as spec_doc

    root = Path(__file__).resolve().parent
    folder = tmp_path / "specs"
    folder.mkdir()
    (folder / "x\n\\input{secret}\n.spec").write_text((root / "specs" / "relay.spec").read_text())
    assert spec_doc([str(folder), "-o", str(tmp_path / "out"), "-q"]) == 0
    [tex] = (tmp_path / "out").glob("*.tex")
    lines = tex.read_text().splitlines()
    assert lines[0].startswith("% Generated by spec-doc from ") and "\\n\\input{secret}\\n.spec" in lines[0]
    assert not any(line.lstrip().startswith("\\input") for line in lines)
