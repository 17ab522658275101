"""python -m easpec.native: build the native module (or find it in the cache) and say where it is and
which BLAS it uses. ``--program PROGRAM.cpp -I DIR``: build a C++ program on a generated host
(spec-compile --target cpp's AGENT_agent.hpp in DIR; cached) and print its path; ``--command``: print
the compiler's command line for it instead (model_io.cpp compiled with it), for a build of your own."""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from . import BuildError, blas, load


def _program(args: argparse.Namespace) -> int:
    from . import build

    source, includes = Path(args.program), tuple(Path(d) for d in args.include)
    missing = [f"--program {source}: no such file"] if not source.is_file() else []
    missing += [f"-I {d}: no such folder" for d in includes if not d.is_dir()]
    if missing:
        print(f"python -m easpec.native: error: {'; '.join(missing)} "
              "(the headers come from spec-compile SPEC --target cpp -o DIR)", file=sys.stderr)
        return 2
    if args.command:
        output = Path(args.output or source.stem)
        print(shlex.join(build.program_command(build.toolchain(), [source, build.HERE / "model_io.cpp"], output,
                                               includes)))
    else:
        print(build.build_program(source, includes))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m easpec.native", description=__doc__.split("\n\n")[0])
    parser.add_argument("--program", metavar="PROGRAM.cpp", help="build this C++ program on a generated host")
    parser.add_argument("-I", dest="include", action="append", default=[], metavar="DIR",
                        help="where the generated headers are (spec-compile --target cpp -o DIR)")
    parser.add_argument("--command", action="store_true", help="print the command line instead of building")
    parser.add_argument("-o", dest="output", help="the program's name in the printed command line")
    args = parser.parse_args(argv)
    try:
        if args.program:
            return _program(args)
        module = load()
    except BuildError as exc:
        print(exc, file=sys.stderr)
        return 1
    print(f"{module.__file__}\nproducts and solve: {blas()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
