"""``spec-test``: property-test every element and behaviour of a spec's agent."""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from easpec.compiler import __version__

os.environ.setdefault("MUJOCO_GL", "egl")

DESCRIPTION = """\
Check the generated transition functions of every element (and every behaviour of a control
subsystem) of an agent on snapshots Hypothesis draws from the declared types: inputs of any value
of their type (optional ones sometimes none), memory around the spec's initial values (--memory).
For each step: no exception (a missing value is handled only by the spec's ?? fallbacks, which are
counted), every output and memory field written is of its declared type and shape, the same
snapshot gives the same result, the fused step equals the functions run one by one, and every
invariant the spec states holds (of the steps whose snapshot satisfies its assumption; an
assumption that held in under 10% of the steps is warned of). A failure prints the shrunk
counterexample in the spec's symbols, with the spec line of what failed. PATH is a .spec file,
a folder of them, or a generated module; kinematic models come from --world, else world.toml in the
spec's folder (with neither, none are registered: spec-test simulates nothing). --target cpp builds
the C++ steps spec-run --target cpp runs and checks each of them as well, and that it gives what the
Python step gives on the same snapshot, bit for bit ("targets agree"); elements the C++ target does
not cover are tested in Python only, and the summary says so.
"""

EPILOG = """\
examples:
  spec-test spec/
  spec-test spec/ --examples 500 --seed 7 --report out/spec-test.json
  spec-test spec/a1.spec --emit tests/test_spec_properties.py
  spec-test spec/ --target cpp --examples 50

exit status: 0 every property held, 1 a property failed or the spec does not compile, 2 usage error.
"""


def main(argv: list[str] | None = None) -> int:
    """``spec-test``; Ctrl-C (SIGINT) ends it with a line and exit 130, not a traceback."""
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print("spec-test: interrupted", file=sys.stderr)
        return 130


def _main(argv: list[str] | None) -> int:
    p = argparse.ArgumentParser(prog="spec-test", description=DESCRIPTION, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    p.add_argument("path", metavar="PATH", help="a .spec file, a folder of them, or a generated module")
    p.add_argument("--version", action="version", version=f"spec-test {__version__}")
    p.add_argument("--agent", help="agent to test when the spec defines several")
    p.add_argument("--examples", type=int, default=200, metavar="N",
                   help="snapshots per element and behaviour (default 200)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the drawing (default 0)")
    p.add_argument("--memory", choices=("around", "arbitrary", "initial"), default="around",
                   help="memory drawn around the spec's initial values (default), from the types alone, "
                        "or kept at the initial values")
    p.add_argument("--world", metavar="FILE", help="world description whose [kinematics] models to register")
    p.add_argument("--element", action="append", default=[], metavar="SYMBOL",
                   help="test only this element (slot or spec symbol; repeatable)")
    p.add_argument("--allow-library", action="append", default=[], metavar="MODULE",
                   help="let operations bind to MODULE (and its submodules) besides easpec.runtime.ops")
    p.add_argument("--target", choices=("python", "cpp"), default="python",
                   help="python: check the generated Python steps (default); cpp: also the C++ steps of the "
                        "elements the C++ target covers (built as spec-run --target cpp builds them; the native "
                        "extra and a C++ compiler), and that they agree with the Python ones bit for bit")
    p.add_argument("--report", metavar="FILE.json", help="write the results as JSON")
    p.add_argument("--emit", metavar="FILE.py", help="also write a pytest file running these checks")
    args = p.parse_args(argv)
    if args.examples < 1:
        p.error("--examples must be at least 1")
    try:
        import hypothesis  # noqa: F401  (spec-test draws its snapshots with it: the testing extra)
    except ModuleNotFoundError:
        from easpec.harness.extras import install_hint

        print(f"spec-test: error: it needs Hypothesis, which is not installed: {install_hint('testing')}",
              file=sys.stderr)
        return 1

    from easpec.harness.loader import SpecError
    from easpec.runtime.world.description import WorldError

    from .agents import load_agent
    from .runner import check_run
    from .stepping import runs
    from .strategies import OpaqueProviderError

    try:
        module = load_agent(args.path, args.agent, args.world, args.allow_library)
    except SpecError as exc:
        sys.stdout.write(exc.report)
        return 1
    except (ImportError, WorldError, ValueError) as exc:
        print(f"spec-test: error: {exc}", file=sys.stderr)
        return 1
    agent = module.AGENT
    selected = runs(agent)
    if args.element:
        known = {r.instance.slot for r in selected} | {r.instance.symbol for r in selected}
        unknown = [e for e in args.element if e not in known]
        if unknown:
            p.error(f"agent {agent.name} has no element with functions named {', '.join(unknown)} "
                    f"(it has: {', '.join(dict.fromkeys(r.instance.symbol for r in selected))})")
        selected = [r for r in selected if {r.instance.slot, r.instance.symbol} & set(args.element)]
    python_only: list[str] = []
    reasons: dict[str, str] = {}  # run label -> why the C++ target does not cover it
    if args.target == "cpp":
        built = _native(args.path)
        if isinstance(built, int):
            return built
        from .native import attach, python_only_lines

        attached = attach(selected, built)
        selected = [r for r, _ in attached]
        python_only = python_only_lines(attached)
        reasons = {r.label: why for r, why in attached if why is not None}

    print(f"spec-test: agent {agent.name} ({agent.source}), {len(selected)} element runs, "
          f"{args.examples} examples each, seed {args.seed}, memory {args.memory}"
          + (f", target cpp ({sum(r.cpp is not None for r in selected)} of the runs in C++ as well)"
             if args.target == "cpp" else ""))
    start = time.perf_counter()
    outcomes = []
    for run in selected:
        try:
            outcome = check_run(run, args.examples, args.seed, args.memory)
        except (OpaqueProviderError, RuntimeError, ValueError) as exc:  # nothing to draw from, memory not built
            print(f"spec-test: error: {run.label}: {exc}", file=sys.stderr)
            return 1
        outcomes.append(outcome)
        v = outcome.violation
        if v is None:
            fell = sum(outcome.fallbacks.values())
            held = f", {len(outcome.invariants)} invariant{'s' * (len(outcome.invariants) > 1)} held " \
                   f"(each required of >= {min(outcome.invariants.values())} steps)" if outcome.invariants else ""
            both = ", Python and C++ agree" if run.cpp is not None else ""
            print(f"  ok    {run.label}: {outcome.examples} steps{both}, {fell} ?? fallbacks{held}, "
                  f"{outcome.seconds:.1f} s")
            for name in outcome.vacuous():
                info = run.definition.invariants[name]
                n, d = outcome.invariants[name], outcome.defaulted.get(name, 0)
                why = f"its assumption held of {n} of {outcome.examples} steps" + \
                    (f", and a ?? default of it decided {d} of those" if d else "")
                print(f"{info.where}: warning: invariant {name} of {run.instance.symbol} says little: {why}")
            for t in run.transitions():
                n = outcome.guards[f"{t.source} -> {t.target}"]
                print(f"        guard {t.source} -> {t.target} held of {n} of {outcome.examples} steps"
                      + ("" if n else f"\n{t.where}: warning: the condition of {t.source} -> {t.target} never held "
                                      f"on a drawn snapshot of {run.label}: the transition is untested"))
            for site in outcome.mostly_default():
                print(f"{site}: warning: {run.label}: {outcome.fell_back_in[site]} of {outcome.examples} drawn steps "
                      f"took this ?? default: they mostly test the hold path, seldom what it guards "
                      f"(a property of your own with narrower strategies tests that: docs/testing.md)")
        else:
            print(f"  FAIL  {run.label}: {v.title}")
            print(f"{v.where or agent.source}: {run.instance.symbol}: {v.message}")
            print("counterexample (shrunk):")
            print(v.counterexample())
    total = time.perf_counter() - start
    failed = [o for o in outcomes if not o.passed]
    for line in python_only:
        print(f"  {line}")
    in_cpp = sum(o.target == "cpp" for o in outcomes)
    print(f"spec-test: {len(outcomes) - len(failed)} passed, {len(failed)} failed in {total:.1f} s"
          + (f"; {in_cpp} runs in Python and C++, {len(outcomes) - in_cpp} in Python only" if args.target == "cpp" else ""))
    if args.report:
        _write_report(Path(args.report), agent, args, outcomes, total, reasons)
    if args.emit:
        from .emit import write_pytest_file

        write_pytest_file(Path(args.emit), args.path, args.agent, selected, args.examples, args.memory,
                          args.allow_library)
        print(f"spec-test: wrote {args.emit}")
    return 1 if failed else 0


def _native(path: str):
    """--target cpp: the C++ steps of the spec at ``path``, built as spec-run --target cpp builds
    them (cached); 1, the error said in one line, when they cannot be."""
    from easpec.harness.extras import install_hint
    from easpec.harness.loader import SpecError

    try:
        from easpec.harness import native
        from easpec.native import BuildError
    except ModuleNotFoundError as exc:
        print(f"spec-test: error: --target cpp needs {exc.name}: {install_hint('native')}", file=sys.stderr)
        return 1
    try:
        return native.build_native(path)
    except (BuildError, SpecError) as exc:
        message = str(exc).rstrip().replace("--native: ", "--target cpp: ", 1)
        print(f"spec-test: error: {message}", file=sys.stderr)
        return 1


def _write_report(path: Path, agent, args, outcomes, total: float, python_only: dict[str, str]) -> None:
    from .properties import describe_value

    def entry(o):
        e = {"element": o.run.instance.symbol, "slot": o.run.instance.slot, "behaviour": o.run.behaviour,
             "passed": o.passed, "examples": o.examples, "seconds": round(o.seconds, 3),
             "fallbacks": o.fallbacks, "fell_back_in": o.fell_back_in, "mostly_default": o.mostly_default(),
             "invariants": {k: {"where": o.run.definition.invariants[k].where, "required": n,
                                "decided_by_default": o.defaulted.get(k, 0), "vacuous": k in o.vacuous()}
                            for k, n in o.invariants.items()},
             "guards": {k: {"held": n} for k, n in o.guards.items()}, "target": o.target}
        if args.target == "cpp" and o.target == "python":
            e["python_only"] = python_only.get(o.run.label)
        if o.violation is not None:
            v, inst = o.violation, o.run.instance
            e["violation"] = {
                "property": v.prop, "target": v.target, "message": v.message, "where": v.where,
                "inputs": {inst.buffers.get(k, k): describe_value(x) for k, x in v.snapshot.inputs.items()},
                "memory": {inst.memory_symbols.get(k, k): describe_value(x) for k, x in v.snapshot.memory.items()},
            }
            if v.parting is not None:
                e["violation"].update(v.parting.as_json())
        return e

    path.parent.mkdir(parents=True, exist_ok=True)
    report = {"agent": agent.name, "source": agent.source, "examples": args.examples, "seed": args.seed,
              "memory": args.memory, "target": args.target, "seconds": round(total, 3), "passed": all(o.passed for o in outcomes),
              "runs": [entry(o) for o in outcomes]}
    path.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
