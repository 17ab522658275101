"""Section 1, the compiler: parse, check and generate of the paper's spec and of synthetic specs
of N agents (make_specs.py), in-process, through the compiler's public stages;
``spec-compile --check`` as a cold process; how fast bad input is rejected.

Specs of more than ``GENERATE_MAX_AGENTS`` agents are parsed and checked, not generated, and have
no cyclic-GC comparison: the compiler's work grows linearly with the agents (the same calls, the
same number of times per agent, at 10 and 100 agents), each agent's module is generated on its own,
and the 1000-agent copy is there for the growth of parse + check. The cold CLI runs up to 100
agents (1000 files would be 1000 of its compiles, ~2 minutes a run).

The synthetic specs of 100 and more agents exceed the parser's input limits (file size, token
count). In-process they are parsed with the limits lifted for the measurement (:func:`parse`,
reported per spec); the cold CLI, which has no option for them, gets such a system as the
parser's hint says: one file per agent.
"""
from __future__ import annotations

import contextlib
import gc
import re
import subprocess
import sys
import time
from pathlib import Path

import make_specs
import paper
from stats import Table, fmt_t, ratio, summary, timed

SEC = "1 compiler (in-process)"
SEC_CLI = "1 compiler (cold CLI)"
UNLIMITED = 1 << 40
GENERATE_MAX_AGENTS = 100
LARGE = 10  # more agents than this: Config.compile_reps_large, cli_runs_large repetitions


def parse(src, sink, unlimited: bool = False):
    """``parse_source(src, sink)``; ``unlimited``: with the parser's input limits lifted."""
    from easpec.compiler import parser

    if not unlimited:
        return parser.parse_source(src, sink)
    return parser.parse_source(src, sink, max_file_bytes=UNLIMITED, max_tokens=UNLIMITED)


def over_parser_limits(src) -> list[str]:
    """The parser's refusals of ``src`` under its own limits (the messages of its ``limit`` errors)."""
    from easpec.compiler.diagnostics import DiagnosticSink

    sink = DiagnosticSink()
    parse(src, sink)
    return [d.message for d in sink.sorted() if d.code == "limit"]


@contextlib.contextmanager
def cyclic_gc(enabled: bool):
    """Run with the cyclic garbage collector on or paused, as compiler.driver runs the stages
    (paused: the AST and model are acyclic trees, freed by reference counting)."""
    was = gc.isenabled()
    (gc.enable if enabled else gc.disable)()
    try:
        yield
    finally:
        (gc.enable if was else gc.disable)()


def compile_once(src, cyclic: bool = False, generate: bool = True) -> tuple[float, float, float | None, int, int]:
    """(parse, check, generate seconds (None: not generated), diagnostics, modules) of one spec."""
    from easpec.compiler.check import check_spec
    from easpec.compiler.codegen import generate_module
    from easpec.compiler.diagnostics import DiagnosticSink

    with cyclic_gc(cyclic):
        sink = DiagnosticSink()
        tp, tree = timed(parse, src, sink, True)
        if tree is None:
            raise RuntimeError(f"{src.name} does not parse: {[str(d) for d in sink.sorted()][:3]}")
        tc, checked = timed(check_spec, tree, sink)
        if not generate:
            return tp, tc, None, len(sink.sorted()), 0
        tg, mods = timed(lambda: [generate_module(checked, a) for a in checked.agents])
    return tp, tc, tg, len(sink.sorted()), len(mods)


def _cold_start(spec: Path, reps: int) -> dict:
    """In fresh processes: importing the compiler, and its first parse over a second one (the
    first loads the parser, from the user's cache or building the LALR tables, and compiles the
    lexer's regular expressions, which spec-compile pays at every start)."""
    code = ("import sys, time; t = time.perf_counter(); from easpec.compiler import parser; "
            "from easpec.compiler.diagnostics import DiagnosticSink; "
            "from easpec.compiler.source import SourceFile; import easpec.compiler.cli; "
            "t_import = time.perf_counter() - t; src = SourceFile(sys.argv[1], open(sys.argv[1]).read()); "
            "ts = []\nfor _ in range(2):\n t = time.perf_counter(); parser.parse_source(src, DiagnosticSink()); "
            "ts.append(time.perf_counter() - t)\nprint(t_import, ts[0] - ts[1])")
    imports, grammar = [], []
    for _ in range(reps):
        out = subprocess.run([sys.executable, "-c", code, str(spec)], capture_output=True, text=True, check=True)
        a, b = out.stdout.split()
        imports.append(float(a))
        grammar.append(float(b))
    return {"import_easpec_compiler_s": summary(imports), "grammar_build_s": summary(grammar)}


def bench_compiler(cfg, table: Table, workdir: Path) -> dict:
    from easpec.compiler.source import SourceFile

    p = paper.load()
    res: dict = {}
    main_name = p.spec.name
    specs: list[tuple[str, SourceFile]] = [(main_name, SourceFile(str(p.spec.relative_to(paper.ROOT)),
                                                                  p.spec.read_text(encoding="utf-8")))]
    for n in cfg.agent_counts:
        specs.append((f"agents_{n}", SourceFile(f"agents_{n}.spec", make_specs.make_spec(n))))
    too_big = {name: over for name, src in specs if (over := over_parser_limits(src))}
    res["parser_limits_lifted_by"] = "parameters"  # parse_source(max_file_bytes=, max_tokens=)

    samples = {name: {"parse": [], "check": [], "generate": [], "parse+check": []} for name, _ in specs}
    info: dict = {}
    for _, src in specs[:2]:  # warm-up: the grammar, template compilation, caches
        compile_once(src)

    def big(name: str) -> bool:
        return name != main_name and int(name.split("_")[1]) > GENERATE_MAX_AGENTS

    def reps_of(name: str) -> int:
        large = name != main_name and int(name.split("_")[1]) > LARGE
        return cfg.compile_reps_large if large else cfg.compile_reps

    gc_on = {name: [] for name, _ in specs}  # for comparison: the cyclic GC left on while compiling
    for rep in range(max(reps_of(n) for n, _ in specs)):
        for name, src in (specs if rep % 2 == 0 else specs[::-1]):  # interleaved, alternating order
            if rep >= reps_of(name):
                continue
            gc.collect()
            tp, tc, tg, ndiag, nmod = compile_once(src, generate=not big(name))
            entry = info.setdefault(name, {"bytes": len(src.text.encode()), "diagnostics": ndiag, "modules": nmod,
                                           "over_parser_limits": too_big.get(name, [])})
            entry["diagnostics"] = max(entry["diagnostics"], ndiag)
            for k, v in (("parse", tp), ("check", tc), ("generate", tg), ("parse+check", tp + tc)):
                if v is not None:
                    samples[name][k].append(v)
            if name != main_name and not big(name):
                gc.collect()
                tp, tc, _, _, _ = compile_once(src, cyclic=True)
                gc_on[name].append(tp + tc)
    for name, _ in specs:
        res[name] = {**info[name], **{k: summary(v) for k, v in samples[name].items()}}
        for k in ("parse", "check", "generate", "parse+check"):
            if not res[name][k].get("n"):
                continue  # not generated (see the module docstring)
            v, spread = fmt_t(res[name][k])
            target, ok = "", None
            if name == main_name and k in ("check", "parse+check"):
                target, ok = "< 50 ms", res[name][k]["median"] < 0.050
            table.add(SEC, f"{name} {k}", v, spread, target, ok)
        if name != main_name:
            over = info[name]["over_parser_limits"]
            table.add(SEC, f"{name} diagnostics", str(info[name]["diagnostics"]),
                      f"{info[name]['bytes'] / 1e6:.2f} MB" + (f"; over {len(over)} parser limit(s), lifted" if over else ""),
                      "0", info[name]["diagnostics"] == 0)
    res["growth"] = _growth(cfg, res, table)
    res["cyclic_gc_on"] = _gc_comparison(cfg, res, gc_on, [(n, s) for n, s in specs[1:] if gc_on[n]], table)
    res["cli"] = _cold_cli(cfg, p.spec, main_name, workdir, table)
    res["bad_input"] = bench_bad_input(p.spec, table, workdir)
    return res


def bench_bad_input(spec: Path, table: Table, workdir: Path) -> dict:
    """The slowest rejection among the whole-file cases of tests/cases/files/ (huge lines, deep
    nesting, 25 000 tokens, bad bytes) and a 10 MB file written here (``spec`` and a comment
    filler): read, check and render, < 2 s."""
    from easpec.compiler.diagnostics import render_text
    from easpec.compiler.driver import compile_paths

    huge = workdir / "ten_megabytes.spec"
    filler = "% " + "x" * 97 + "\n"
    huge.write_text(spec.read_text(encoding="utf-8") + filler * (10 * 1024 * 1024 // len(filler)), encoding="utf-8")
    seconds = {}
    for path in [*sorted((paper.ROOT / "tests" / "cases" / "files").glob("*.spec")), huge]:
        t_compile, result = timed(compile_paths, [path])
        t_render, _ = timed(render_text, result.diagnostics, result.sources)
        seconds[path.name] = t_compile + t_render
    worst = max(seconds, key=seconds.__getitem__)
    table.add("1 compiler (bad input)", f"slowest of {len(seconds)} bad files ({worst})",
              f"{seconds[worst] * 1e3:.0f} ms", "", "< 2 s", seconds[worst] < 2.0)
    return {"seconds": seconds, "worst": worst}


def _growth(cfg, res: dict, table: Table) -> dict:
    """Each stage's cost for N agents over its cost for N/10 (linear: 10x)."""
    growth = {}
    counts = list(cfg.agent_counts)
    for small, big in zip(counts, counts[1:]):
        for k in ("parse", "check", "generate", "parse+check"):
            if not res[f"agents_{big}"][k].get("n"):
                continue  # not generated
            r = ratio(res[f"agents_{big}"][k], res[f"agents_{small}"][k])
            growth[f"{big}/{small} {k}"] = r
            if big == 1000 and small == 100:
                table.add(SEC, f"growth 1000/100 agents, {k}", f"{r:.2f}x", "", "<= 12x", r <= 12)
            elif k == "parse+check":
                table.add(SEC, f"growth {big}/{small} agents, {k}", f"{r:.2f}x", "", f"linear: {big // small}x")
    return growth


def _gc_comparison(cfg, res: dict, gc_on: dict, specs: list, table: Table) -> dict:
    """For comparison: the cyclic GC on while parsing and checking (its full collections rescan
    every live node, which made big specs superlinear)."""
    out: dict = {}
    for name, _ in specs:
        st = summary(gc_on[name])
        out[name] = {"parse+check": st, "slowdown": st["median"] / res[name]["parse+check"]["median"]}
        v, spread = fmt_t(st)
        table.add(SEC, f"for comparison, cyclic GC on: {name} parse+check", v, spread)
    counts = [n for n in cfg.agent_counts if f"agents_{n}" in out]
    for small, big in zip(counts, counts[1:]):
        r = out[f"agents_{big}"]["parse+check"]["median"] / out[f"agents_{small}"]["parse+check"]["median"]
        out[f"growth {big}/{small}"] = r
        table.add(SEC, f"for comparison, cyclic GC on: growth {big}/{small}, parse+check", f"{r:.2f}x")
    return out


_LINK_MISSING = re.compile(r"^\S+:\d+:\d+: error: .*\[link-missing\]$")


def _only_links_outside(stdout: str) -> bool:
    """Whether every error is a link to an agent outside the copies: make_specs leads the copies'
    transmission buffers there (each copy is a_1 alone), and a unit of several agents reports each
    such link as missing. The check ran in full; only its verdict is expected to be 1."""
    errors = [line for line in stdout.splitlines() if ": error: " in line]
    return bool(errors) and all(_LINK_MISSING.match(line) for line in errors)


def _cold_cli(cfg, spec: Path, main_name: str, workdir: Path, table: Table) -> dict:
    from easpec.compiler.source import SourceFile

    exe = Path(sys.executable).with_name("spec-compile")
    base = [str(exe)] if exe.exists() else [sys.executable, "-m", "easpec.compiler.cli"]
    targets: list[tuple[str, Path]] = [(main_name, spec)]
    for n in cfg.cli_agent_counts:
        text = make_specs.make_spec(n)
        if over_parser_limits(SourceFile(f"agents_{n}.spec", text)):  # as the parser's hint says
            folder = workdir / f"agents_{n}"
            folder.mkdir(parents=True, exist_ok=True)
            for j, agent_text in enumerate(make_specs.agent_files(n), 1):
                (folder / f"a_{j}.spec").write_text(agent_text, encoding="utf-8")
            targets.append((f"agents_{n} ({n} files)", folder))
        else:
            path = workdir / f"agents_{n}.spec"
            path.write_text(text, encoding="utf-8")
            targets.append((f"agents_{n}", path))

    def runs_of(name: str) -> int:
        large = name != main_name and int(name.split("_")[1].split()[0]) > LARGE
        return cfg.cli_runs_large if large else cfg.cli_runs

    samples: dict[str, list] = {name: [] for name, _ in targets}
    for rep in range(max(runs_of(n) for n, _ in targets)):
        for name, path in targets:
            if rep >= runs_of(name):
                continue
            t0 = time.perf_counter()
            proc = subprocess.run([*base, "--check", str(path)], cwd=paper.ROOT, capture_output=True, text=True)
            samples[name].append(time.perf_counter() - t0)
            if proc.returncode != 0 and not _only_links_outside(proc.stdout):
                raise RuntimeError(f"spec-compile --check {path} failed:\n{proc.stdout}{proc.stderr}")
    cli: dict = {name: summary(v) for name, v in samples.items()}
    for name in samples:
        v, spread = fmt_t(cli[name])
        table.add(SEC_CLI, f"spec-compile --check {name}", v, spread)
    cli.update(_cold_start(spec, max(1, min(3, cfg.cli_runs))))
    for key, label in (("import_easpec_compiler_s", "of which: import easpec.compiler.cli"),
                       ("grammar_build_s", "of which: first parse - second (parser from the cache, lexer regexes)")):
        v, spread = fmt_t(cli[key])
        table.add(SEC_CLI, label, v, spread)
    return cli
