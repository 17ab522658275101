"""``spec-doc``: the documents of a checked spec, in the forms the paper uses."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from easpec.compiler import __version__
from easpec.compiler.cli import collect_spec_files

from . import dataflow, latex, structure
from .content import file_stem
from .html import index_html
from .reading import read

DESCRIPTION = """\
Check embodied-agent specifications (.spec) and write, for every agent, its documents in the forms
of "Specification of visual servo structures" (PAR 2/2012):

  AGENT.tex              LaTeX (article class, amsmath, amssymb): elements and buffers, every
                         transition function as equations in the paper's notation, behaviours,
                         types with frames, operations and constants
  AGENT-structure.svg    the structure figure (Figs. 2-3): real effectors and receptors at the
                         bottom, virtual ones above, the control subsystem on top, buffers and links
  FUNCTION.svg           one dataflow diagram per transition function (Figs. 5-11): input buffers
                         and memory fields, one block per operation or operator, output buffers
  *.dot                  each diagram as Graphviz DOT (labels in spec text, texlbl in LaTeX)
  index.html             all of it on one page, formulas as SVG: no network needed

Nothing but Python is needed: formulas are set by matplotlib's mathtext, the diagrams are laid out
in Python. A spec with errors gets the same diagnostics as spec-compile and no documents.
"""

EPILOG = """\
examples:
  spec-doc spec/ -o out/doc         documents of every agent of every .spec under spec/
  spec-doc spec/a1.spec -o out/doc  then open out/doc/index.html

file names: agent a_1 -> a_1.tex, a_1-structure.svg; function ^{c,e}f_{1,3} -> f_c_e_1_3.svg.
exit status: 0 written, 1 errors in a spec (nothing written) or DIR not writable, 2 usage error.
"""


def _outputs(specs, progress=None) -> dict[str, str]:
    """Every document and figure, by file name; ``progress(text)`` hears of each agent and
    function as it is set (its formulas take most of the time)."""
    out: dict[str, str] = {}
    owners: dict[str, str] = {}
    say = progress or (lambda text: None)
    total = sum(len(element.functions) for spec in specs for agent in spec.agents for element in agent.elements)
    done = 0

    def put(name: str, text: str, owner: str) -> None:
        if name in out:
            raise ValueError(f"{owner} and {owners[name]} would both be written as {name}")
        out[name], owners[name] = text, owner

    for spec in specs:
        for agent in spec.agents:
            owner = f"agent {agent.sym.spec} of {spec.file}"
            stem = file_stem(agent.sym)
            say(f"agent {agent.sym.spec} of {spec.file}: its document and structure")
            put(f"{stem}.tex", latex.agent_tex(spec, agent), owner)
            put(f"{stem}-structure.svg", structure.to_svg(agent), owner)
            put(f"{stem}-structure.dot", structure.to_dot(agent), owner)
            for element in agent.elements:
                for f in element.functions:
                    done += 1
                    say(f"[{done}/{total}] dataflow of {f.sym.spec}")
                    graph = dataflow.build(f, element)
                    put(f"{file_stem(f.sym)}.svg", dataflow.to_svg(graph), f"{f.sym.spec} of {owner}")
                    put(f"{file_stem(f.sym)}.dot", dataflow.to_dot(graph), f"{f.sym.spec} of {owner}")
    say("index.html")
    out["index.html"] = index_html(list(specs))
    return out


def _cannot_write(out: Path, exc: OSError) -> int:
    print(f"spec-doc: error: cannot write to {out.as_posix()}: {exc.strerror or exc}", file=sys.stderr)
    return 1


def main(argv: list[str] | None = None) -> int:
    """``spec-doc``; Ctrl-C (SIGINT) ends it with a line and exit 130, not a traceback."""
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print("spec-doc: interrupted", file=sys.stderr)
        return 130


def _main(argv: list[str] | None) -> int:
    parser = argparse.ArgumentParser(prog="spec-doc", description=DESCRIPTION, epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    parser.add_argument("paths", nargs="+", metavar="PATH", help=".spec files or folders of them")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="folder for the documents")
    parser.add_argument("-q", "--quiet", action="store_true", help="do not list the files written")
    parser.add_argument("--version", action="version", version=f"spec-doc {__version__}")
    args = parser.parse_args(argv)
    files, missing = collect_spec_files(args.paths)
    if missing:
        for m in missing:
            print(f"spec-doc: error: {m}", file=sys.stderr)
        return 2
    reading = read(files)
    sys.stdout.write(reading.diagnostics)
    if not reading.ok:
        print(reading.summary, file=sys.stderr)
        return 1
    out = Path(args.output)
    try:
        out.mkdir(parents=True, exist_ok=True)  # before the work: a folder it cannot make fails at once
    except OSError as exc:
        return _cannot_write(out, exc)
    def progress(text: str) -> None:
        if not args.quiet:
            print(f"spec-doc: {text}", file=sys.stderr, flush=True)

    try:
        outputs = _outputs(reading.specs, progress)
    except ValueError as exc:
        print(f"spec-doc: error: {exc}", file=sys.stderr)
        print("hint: number the agents apart (a_1, a_2, ...)", file=sys.stderr)
        return 1
    try:
        for name, text in sorted(outputs.items()):
            target = out / name
            tmp = target.with_name(target.name + ".tmp")
            tmp.write_text(text, encoding="utf-8")
            tmp.replace(target)
    except OSError as exc:
        return _cannot_write(out, exc)
    if not args.quiet:
        print(f"wrote {len(outputs)} files to {out.as_posix()}: "
              + ", ".join(n for n in sorted(outputs) if not n.endswith(".dot")), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
