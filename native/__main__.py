"""python -m easpec.native: build the native module (or find it in the cache) and say where it is and
which BLAS it uses."""
from __future__ import annotations

import sys

from . import BuildError, blas, load


def main() -> int:
    try:
        module = load()
    except BuildError as exc:
        print(exc, file=sys.stderr)
        return 1
    print(f"{module.__file__}\nproducts and solve: {blas()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
