"""``python -m validation``: the matrix, the same command as ``validation/run_matrix.py``."""

import sys

from validation.run_matrix import entry

sys.exit(entry())
