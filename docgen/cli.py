"""``spec-doc``: the documents of a checked spec, in the forms the paper uses."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from easpec.compiler import __version__
from easpec.compiler.cli import collect_spec_files

from . import dataflow, latex, pdf, statemachine, structure
from .content import file_stem, task_file
from .html import index_html
from .reading import read
from .svg import Canvas

DESCRIPTION = """\
Check embodied-agent specifications (.spec) and write, for every agent, its documents in the forms
of "Specification of visual servo structures" (PAR 2/2012):

  AGENT.tex              LaTeX (article class; amsmath, amssymb, array, longtable, graphicx):
                         elements and buffers (tables that wrap to the text width), every transition
                         function as equations in the paper's notation, behaviours, tasks, types
                         with frames, operations and constants; it includes the figures' PDFs
  AGENT-structure.svg    the structure figure (Figs. 2-3): real effectors and receptors at the
                         bottom, virtual ones above, the control subsystem on top, buffers and links;
                         other agents its transmission buffers link it to (when their specs are read
                         too) above it
  AGENT-ELEMENT-TASK.svg each task as a state machine: its behaviours as states, the initial one
                         marked, transitions labelled with their conditions
  FUNCTION.svg           one dataflow diagram per transition function (Figs. 5-11): input buffers
                         and memory fields, one block per operation or operator, output buffers; a
                         big one in bands, one per statement, the inputs of big blocks labelled
  *.pdf                  each figure as PDF, for the LaTeX (several pages for a banded diagram)
  *.dot                  each figure as Graphviz DOT (labels in spec text, texlbl in LaTeX)
  index.html             all of it on one page, formulas as SVG: no network needed; an anchor for
                         every function, behaviour and task

Nothing but Python is needed: formulas are set by matplotlib's mathtext, the figures are laid out
in Python and written as PDF by matplotlib. A spec with errors gets the same diagnostics as
spec-compile and no documents.
"""

EPILOG = """\
examples:
  spec-doc spec/ -o out/doc         documents of every agent of every .spec under spec/, linked
  spec-doc spec/a1.spec -o out/doc  then open out/doc/index.html, or run pdflatex on out/doc/a_1.tex

file names: agent a_1 -> a_1.tex, a_1-structure.svg; task track_ball of c_1 -> a_1-c_1-track_ball.svg;
function ^{c,e}f_{1,3} -> f_c_e_1_3.svg (and .pdf, .dot beside each).
exit status: 0 written, 1 errors in a spec (nothing written) or DIR not writable, 2 usage error.
"""


class _Files:
    """The documents by file name (text, or bytes for a PDF), each written once."""

    def __init__(self) -> None:
        self.out: dict[str, str | bytes] = {}
        self.owners: dict[str, str] = {}
        self.sizes: latex.FigureSizes = {}  # the PDF pages of each figure, for the LaTeX that includes it

    def put(self, name: str, data: str | bytes, owner: str) -> None:
        if name in self.out:
            raise ValueError(f"{owner} and {self.owners[name]} would both be written as {name}")
        self.out[name], self.owners[name] = data, owner

    def figure(self, svg_name: str, canvas: Canvas, dot: str, owner: str) -> None:
        """A figure as SVG (for the HTML), PDF (for the LaTeX, next to it) and DOT."""
        stem = svg_name.removesuffix(".svg")
        self.put(svg_name, canvas.to_string(), owner)
        self.put(stem + ".pdf", pdf.to_pdf(canvas), owner)
        self.put(stem + ".dot", dot, owner)
        self.sizes[svg_name] = pdf.page_sizes(canvas)


def _agent_files(files: _Files, spec, agent, say, counter: list[int], total: int) -> None:
    owner = f"agent {agent.sym.spec} of {spec.file}"
    stem = file_stem(agent.sym)
    say(f"agent {agent.sym.spec} of {spec.file}: its structure and tasks")
    files.figure(f"{stem}-structure.svg", structure.draw(agent), structure.to_dot(agent), owner)
    for element in agent.elements:
        for task in element.tasks:
            files.figure(task_file(agent, element, task), statemachine.draw(agent, element, task),
                         statemachine.to_dot(agent, element, task), f"task {task.name} of {owner}")
    for element in agent.elements:
        for f in element.functions:
            counter[0] += 1
            say(f"[{counter[0]}/{total}] dataflow of {f.sym.spec}")
            graph = dataflow.build(f, element, spec.operations)
            files.figure(f"{file_stem(f.sym)}.svg", dataflow.draw(graph), dataflow.to_dot(graph),
                         f"{f.sym.spec} of {owner}")
    say(f"agent {agent.sym.spec} of {spec.file}: its document")
    files.put(f"{stem}.tex", latex.agent_tex(spec, agent, files.sizes), owner)


def _outputs(specs, progress=None) -> dict[str, str | bytes]:
    """Every document and figure, by file name; ``progress(text)`` hears of each agent and
    function as it is set (its formulas take most of the time)."""
    files = _Files()
    say = progress or (lambda text: None)
    total = sum(len(element.functions) for spec in specs for agent in spec.agents for element in agent.elements)
    counter = [0]
    for spec in specs:
        for agent in spec.agents:
            _agent_files(files, spec, agent, say, counter, total)
    say("index.html")
    files.out["index.html"] = index_html(list(specs))
    return files.out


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
            if isinstance(text, bytes):
                tmp.write_bytes(text)
            else:
                tmp.write_text(text, encoding="utf-8")
            tmp.replace(target)
    except OSError as exc:
        return _cannot_write(out, exc)
    if not args.quiet:
        print(f"wrote {len(outputs)} files to {out.as_posix()}: "
              + ", ".join(n for n in sorted(outputs) if n.endswith((".tex", ".html"))) + ", and their figures "
              "(.svg for the HTML, .pdf for the LaTeX, .dot)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
