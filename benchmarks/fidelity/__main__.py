"""``python -m benchmarks.fidelity``: see :mod:`benchmarks.fidelity`."""

import sys

from benchmarks.fidelity.cli import main

sys.exit(main())
