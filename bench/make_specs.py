"""Synthetic specifications for the compiler and runtime benchmarks: one file with N agents
a_1 .. a_N, each a copy of the paper's agent a_1 (spec/a1.spec) re-indexed for agent j.

The declarations before ``agent a_1`` (libraries, types, operations, constants) are kept once.
The agent's body is copied with its comments removed and whitespace collapsed (they are not
elements, and without them 1000 copies stay under the parser's 4 MiB input limit), and every
index that names the agent is replaced by j (compiler/check_declarations.py: the first right
subscript of an element, of its buffers and memory, and of its functions is the agent number):

    a_1 -> a_j, E_1 -> E_j, c_1 -> c_j, R_{1,l} -> R_{j,l}, e_{1,n} -> e_{j,n}, r_{1,k} -> r_{j,k},
    ^e_x E_{1,1} -> ^e_x E_{j,1}, ^r_y R_{1,2,2} -> ^r_y R_{j,2,2}, ^c c_1 -> ^c c_j,
    ^{c,e}f_{1,m} -> ^{c,e}f_{j,m}, ...

Device names get the agent number too (a_1 keeps the paper's "irp6", "R_1_1", "R_1_2";
a_j has "irp6_j", "R_j_1", "R_j_2": a name indexed by the agent gets j in its place, another
name the suffix _j), so that N agents can share one world or one set of doubles.
The spec copied is the one bench/paper.toml names. Links to other agents (transmission buffers
^T_x c_{1,p}, frames a_p.F of another agent) of copy j lead to agent a_{N+p-1}, outside the N copies
(so no copy talks to itself or to another copy): each copy is checked as an agent compiled alone.

    python bench/make_specs.py 1 10 100 1000 -o /tmp/specs      # writes agents_1.spec, ...
"""
from __future__ import annotations

import argparse
import re
from pathlib import Path

import paper

# a main letter of an agent-indexed symbol, then its first right subscript "1"
_SINGLE = re.compile(r"(?<![A-Za-z0-9\\])([aERercf])_1(?![0-9A-Za-z{'])")
_MULTI = re.compile(r"(?<![A-Za-z0-9\\])([ERercf])_\{1,")
_DEVICE = re.compile(r'device\s+"([^"]*)"')
_COMMENT = re.compile(r"%[^\n]*")
_AGENT_INDEXED_DEVICE = re.compile(r"([A-Za-z]+)_1_(\w+)")  # letters, the agent's index 1, the rest


def split_a1(text: str) -> tuple[str, str]:
    """(shared declarations, the text of ``agent a_1 { ... }``)."""
    start = text.index("agent a_1")
    return text[:start], text[start:]


def _compact(body: str) -> str:
    body = _COMMENT.sub("", body)
    lines = [" ".join(line.split()) for line in body.splitlines()]
    return "\n".join(line for line in lines if line) + "\n"


def device_name(name: str, j: int) -> str:
    if j == 1:
        return name
    m = _AGENT_INDEXED_DEVICE.fullmatch(name)
    return f"{m.group(1)}_{j}_{m.group(2)}" if m else f"{name}_{j}"


_TRANSMISSION = re.compile(r"(\^T_[xy]\s*c_\{1,)([0-9]+)\}")
_OTHER_AGENT_FRAME = re.compile(r"(?<![A-Za-z0-9\\])a_([0-9]+)\.")


def reindex(body: str, j: int, n: int = 1) -> str:
    """The agent body of a_1 for agent a_j of a system of ``n`` copies."""
    def outside(p: str) -> str:
        return str(n + int(p) - 1) if p != "1" else p

    body = _TRANSMISSION.sub(lambda m: f"{m.group(1)}{outside(m.group(2))}}}", body)
    body = _OTHER_AGENT_FRAME.sub(lambda m: f"a_{outside(m.group(1))}.", body)
    body = _DEVICE.sub(lambda m: f'device "{device_name(m.group(1), j)}"', body)
    # protect device strings from the symbol rewriting
    strings: list[str] = []

    def keep(m: re.Match) -> str:
        strings.append(m.group(0))
        return f"\x00{len(strings) - 1}\x00"

    body = re.sub(r'"[^"\n]*"', keep, body)
    body = _MULTI.sub(lambda m: f"{m.group(1)}_{{{j},", body)
    body = _SINGLE.sub(lambda m: f"{m.group(1)}_{j}", body)
    return re.sub(r"\x00(\d+)\x00", lambda m: strings[int(m.group(1))], body)


def _parts(a1_text: str | None) -> tuple[str, str]:
    """(shared declarations, agent body), both compacted, of the paper's spec or ``a1_text``."""
    text = paper.load().spec.read_text(encoding="utf-8") if a1_text is None else a1_text
    head, body = split_a1(text)
    return _compact(head), _compact(body)


def make_spec(n: int, a1_text: str | None = None) -> str:
    """One spec with agents a_1 .. a_n shaped like the paper's a_1."""
    if n < 1:
        raise ValueError("n must be >= 1")
    head, body = _parts(a1_text)
    parts = [f"% synthetic: {n} agent(s) shaped like a_1 of the paper's spec (bench/make_specs.py)\n", head]
    parts.extend(reindex(body, j, n) for j in range(1, n + 1))
    return "".join(parts)


def agent_files(n: int, a1_text: str | None = None) -> list[str]:
    """The same system as ``make_spec(n)`` as one file per agent (each with the shared
    declarations), the form the parser's limits ask for when one file would be too large."""
    head, body = _parts(a1_text)
    return [f"% synthetic: agent {j} of {n} (bench/make_specs.py)\n{head}{reindex(body, j, n)}" for j in range(1, n + 1)]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("counts", nargs="*", type=int, default=[1, 10, 100, 1000])
    p.add_argument("-o", "--out", default="bench/specs", help="output folder (default bench/specs)")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for n in args.counts:
        path = out / f"agents_{n}.spec"
        path.write_text(make_spec(n), encoding="utf-8")
        print(f"wrote {path} ({path.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
