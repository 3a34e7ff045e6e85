"""``python -m bondgraph``: the ``bondgraph`` command line (see :mod:`bondgraph.cli`)."""

import sys

from bondgraph.cli import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
