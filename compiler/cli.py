"""``spec-compile``: check specifications and generate their Python modules."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __version__
from .diagnostics import render_json, render_sarif, render_text, summary_line
from .driver import compile_paths

DESCRIPTION = """\
Check embodied-agent specifications (.spec) and compile each agent into a Python module
that runs under easpec.runtime's scheduler.

The checker reports, as file:line:col with the source line and a hint:
syntax errors, undefined or duplicate names, wrong index arity, functions whose kind
^{a,b}f does not match what they write, reads of output buffers or of instant i+1,
writes of input buffers, two writers of one buffer in a behaviour, producer/consumer
links of different types, and compositions of transformations whose frames differ.
"""

EPILOG = """\
examples:
  spec-compile --check spec/            check every .spec file under spec/
  spec-compile spec/a1.spec -o generated/
  spec-compile --check --diagnostics-format json spec/a1.spec
  spec-compile --timing spec/           age bounds of the sensor data behind each effector command

exit status: 0 no errors (warnings allowed), 1 errors found, 2 usage error.
"""


def collect_spec_files(paths: list[str]) -> tuple[list[Path], list[str]]:
    """The .spec files named or under the folders named, and the paths that are neither."""
    files: list[Path] = []
    missing: list[str] = []
    for p in paths:
        path = Path(p)
        if path.is_dir():
            found = sorted(path.rglob("*.spec"))
            if not found:
                missing.append(f"{p}: no .spec files in this folder")
            files.extend(found)
        elif path.is_file():
            files.append(path)
        else:
            missing.append(f"{p}: no such file or folder")
    return files, missing


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="spec-compile", description=DESCRIPTION, epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    parser.add_argument("paths", nargs="+", metavar="PATH", help=".spec files or folders of them; - reads a spec "
                        "from standard input (named <stdin> in diagnostics)")
    parser.add_argument("--check", action="store_true", help="only check; write nothing")
    parser.add_argument("-o", "--output", default="generated", metavar="DIR",
                        help="folder for the generated modules (default: generated)")
    parser.add_argument("--diagnostics-format", choices=("text", "json", "sarif"), default="text",
                        help="text for people (default), json for editors and tools, sarif (SARIF 2.1.0) for "
                             "code-scanning services")
    parser.add_argument("--timing", action="store_true",
                        help="report, per behaviour, each receptor-to-effector chain with the minimum and "
                             "maximum age of its sensor data (implies --check); with json, stdout is the "
                             "list of chains and the diagnostics go to stderr")
    parser.add_argument("--target", choices=("python", "cpp"), default="python",
                        help="python: the modules spec-run runs (default); cpp: each agent's steps in C++ on the "
                             "native operations (AGENT_native.cpp; docs/native.md), and what they cover")
    parser.add_argument("--version", action="version", version=f"spec-compile {__version__}")
    args = parser.parse_args(argv)
    if args.paths.count("-") > 1:
        parser.error("- (standard input) can be given once")
    stdin = sys.stdin.buffer.read() if "-" in args.paths else None
    files, missing = collect_spec_files([p for p in args.paths if p != "-"])
    if missing:
        for m in missing:
            print(f"spec-compile: error: {m}", file=sys.stderr)
        return 2
    count = len(files) + (stdin is not None)
    if args.timing:
        return _timing(files, args.diagnostics_format, stdin)
    result = compile_paths(files, generate=not args.check and args.target == "python", stdin=stdin)
    if args.diagnostics_format == "json":
        sys.stdout.write(render_json(result.diagnostics))
    elif args.diagnostics_format == "sarif":
        sys.stdout.write(render_sarif(result.diagnostics, "spec-compile", __version__))
    else:
        sys.stdout.write(render_text(result.diagnostics, result.sources))
        print(summary_line(result.diagnostics, count), file=sys.stderr)
    if not result.ok:
        return 1
    if not args.check:
        from .codegen import PACKAGE_INIT  # Jinja2 and the templates: not needed to only check

        out = Path(args.output)
        try:
            if args.target == "cpp":
                _write_cpp(out, result, args.diagnostics_format == "text")
            else:
                _write_modules(out, PACKAGE_INIT, result.modules, args.diagnostics_format == "text")
        except OSError as exc:
            print(f"spec-compile: error: -o {out}: cannot write the generated modules: "
                  f"{exc.strerror or exc}{f' ({exc.filename})' if exc.filename else ''}", file=sys.stderr)
            return 1
    return 0


def _write_modules(out: Path, package_init: str, modules: dict[str, str], say: bool) -> None:
    """The generated modules into ``out`` (and its package's ``__init__.py``)."""
    _write_files(out, [("__init__.py", package_init), *sorted(modules.items())], say, quiet=("__init__.py",))


def _write_files(out: Path, files: list[tuple[str, str]], say: bool, quiet: tuple[str, ...] = ()) -> None:
    """Files into ``out``, each written whole or not at all (a temporary file renamed over it;
    removed if writing fails)."""
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(20, "not a folder", str(out))
    out.mkdir(parents=True, exist_ok=True)
    for name, text in files:
        target = out / name
        tmp = target.with_name(target.name + ".tmp")
        try:
            tmp.write_text(text, encoding="utf-8")
            tmp.replace(target)
        except OSError:
            tmp.unlink(missing_ok=True)
            raise
        if say and name not in quiet:
            print(f"wrote {target.as_posix()}", file=sys.stderr)


def _write_cpp(out: Path, result, say: bool) -> None:
    """Each agent's C++ translation unit into ``out`` (``AGENT_native.cpp``), what it covers, and
    its C++ host (``AGENT_agent.hpp``: the steps and a class running them, no Python)."""
    from .cpp import generate_cpp
    from .cpp_host import checks_said, generate_host

    units: dict[str, str] = {}
    for spec in result.checked:
        for agent in spec.agents:
            text, coverage = generate_cpp(spec, agent, __version__)
            units[f"{agent.slot}_native.cpp"] = text
            units[f"{agent.slot}_agent.hpp"], host = generate_host(spec, agent, __version__)
            if say:
                print(f"spec-compile: {agent.slot} host ({agent.slot}_agent.hpp) runs: {', '.join(host.modes) or 'nothing'}"
                      + "".join(f"; not {n}: {why}" for n, why in host.refused.items()), file=sys.stderr)
                print(f"spec-compile: {agent.slot} host {checks_said(host)}", file=sys.stderr)
                for c in coverage:
                    missing = "".join(f"; not {s}: {why}" for s, why in c.missing)
                    print(f"spec-compile: {agent.slot} {c.definition}: "
                          f"{', '.join(c.steps) or 'nothing'} in C++{missing}", file=sys.stderr)
    _write_files(out, sorted(units.items()), say)


def _timing(files: list[Path], diagnostics_format: str, stdin: bytes | None = None) -> int:
    from .timing import render_timing_json, render_timing_text, timing_of

    result = compile_paths(files, generate=False, stdin=stdin)
    reports, diagnostics = timing_of(result)
    if diagnostics_format in ("json", "sarif"):
        sys.stdout.write(render_timing_json(reports))
        sys.stderr.write(render_json(diagnostics) if diagnostics_format == "json"
                         else render_sarif(diagnostics, "spec-compile", __version__))
    else:
        sys.stdout.write(render_text(diagnostics, result.sources))
        sys.stdout.write(render_timing_text(reports))
        print(summary_line(diagnostics, len(files) + (stdin is not None)), file=sys.stderr)
    return 0 if result.ok else 1


if __name__ == "__main__":
    sys.exit(main())
