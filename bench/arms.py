#!/usr/bin/env python
"""The paper's agent on three arms: examples/README.md's "Measured" table. Each arm's spec (the
paper's, examples/ur5e's, examples/panda's, as ``paper.toml``'s ``[arms]`` lists them) runs each
servo and the position motion for 20 simulated seconds as ``spec-run PATH --behaviour B --duration
20`` does, against the world beside it; the figures are its metrics.json's (errors from MuJoCo's
ground truth after the settle time). Prints the table in the README's format.

    python bench/arms.py                 # 9 runs of 20 s, a minute or two
    python bench/arms.py --duration 3    # quicker, other figures
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


@dataclass(frozen=True)
class Arms:
    """``paper.toml``'s ``[arms]``: each pair is (what the table calls it, what spec-run is given)."""

    duration_s: float
    servos: tuple[tuple[str, str], ...]
    reaching: tuple[str, str]  # the motion whose final error the table shows
    rows: tuple[tuple[str, str], ...]

    @property
    def behaviours(self) -> tuple[str, ...]:
        return tuple(b for _, b in self.servos) + (self.reaching[1],)


def load(path: Path = HERE / "paper.toml") -> Arms:
    data = tomllib.loads(path.read_text(encoding="utf-8"))["arms"]
    return Arms(float(data["duration_s"]), tuple(map(tuple, data["servos"])), tuple(data["reaching"]),
                tuple(map(tuple, data["rows"])))


def run(spec: str, behaviour: str, duration_s: float, out: Path) -> dict:
    """One spec-run, in this process; its metrics.json."""
    from easpec.harness.cli import main as spec_run

    argv = [str(ROOT / spec), "--behaviour", behaviour, "--duration", f"{duration_s:g}", "--out", str(out),
            "--no-plot", "--quiet"]
    if spec_run(argv) != 0:
        raise SystemExit(f"bench/arms.py: spec-run {' '.join(argv)} failed")
    return json.loads((out / "metrics.json").read_text(encoding="utf-8"))


def measure(arms: Arms, duration_s: float | None = None, echo: bool = False) -> dict[str, dict[str, dict]]:
    """Row name -> behaviour -> metrics.json, every arm and behaviour run once."""
    duration_s = arms.duration_s if duration_s is None else duration_s
    measured: dict[str, dict[str, dict]] = {}
    with tempfile.TemporaryDirectory(prefix="easpec-arms-") as tmp:
        for name, spec in arms.rows:
            for behaviour in arms.behaviours:
                if echo:
                    print(f"{name}: {behaviour} ({duration_s:g} s)", file=sys.stderr)
                out = Path(tmp) / f"{Path(spec).stem}-{behaviour}"
                measured.setdefault(name, {})[behaviour] = run(spec, behaviour, duration_s, out)
    return measured


def _mm(metres: float) -> str:
    return f"{metres * 1e3:.1f}"


def _final(metres: float) -> str:
    """A final error: in nanometres below a micrometre, else in millimetres."""
    return f"{metres * 1e9:.0f} nm" if metres < 1e-6 else f"{_mm(metres)} mm"


def row(arms: Arms, name: str, metrics: dict[str, dict]) -> str:
    servos = [f"{_mm(metrics[b]['rms_error_m'])} / {_mm(metrics[b]['max_error_m'])} mm" for _, b in arms.servos]
    lost = sum(metrics[b]["target_lost_frames"] for _, b in arms.servos)
    final = _final(metrics[arms.reaching[1]]["final_position_error_m"])
    return f"| {name} | " + " | ".join(servos + [f"{lost} frames", final]) + " |"


def table(arms: Arms, measured: dict[str, dict[str, dict]]) -> str:
    """The README's table: a row per arm."""
    head = (["arm"] + [f"{shown} RMS / max" for shown, _ in arms.servos] + ["target lost"]
            + [f"{arms.reaching[0]}: final error"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return "\n".join(lines + [row(arms, name, measured[name]) for name, _ in arms.rows])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration", type=float, default=None, help="simulated seconds per run (default: paper.toml's)")
    p.add_argument("--json", type=Path, default=None, help="also write every run's metrics to this file")
    args = p.parse_args(argv)
    arms = load()
    measured = measure(arms, args.duration, echo=True)
    if args.json is not None:
        args.json.write_text(json.dumps(measured, indent=1), encoding="utf-8")
    print(table(arms, measured))
    return 0


if __name__ == "__main__":
    sys.exit(main())
