"""The two-link planar arm: ``python examples/planar_arm.py`` diagnoses a friction fault.

The model itself lives in the package, :mod:`bondgraph.examples.planar_arm`; this file is
the script and the path the CLI can load (``examples/planar_arm.py:planar_arm``).
"""

from bondgraph.examples.planar_arm import *  # noqa: F403
from bondgraph.examples.planar_arm import main

if __name__ == "__main__":
    main()
