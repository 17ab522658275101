"""``python -m easpec.lsp``: the same as ``spec-lsp``."""
import sys

from .server import main

sys.exit(main())
