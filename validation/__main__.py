"""``python -m validation``: the matrix, the same command as ``validation/run_matrix.py``."""

import sys

from core.cli import run
from validation.run_matrix import PROG, main

sys.exit(run(main, prog=PROG))
