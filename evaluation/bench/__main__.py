"""``python -m evaluation.bench``: see :mod:`evaluation.bench.cli`."""

import sys

from .cli import main

sys.exit(main(sys.argv[1:]))
