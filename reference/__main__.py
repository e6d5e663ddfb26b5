"""``python -m reference``: see `reference.cli`."""

import sys

from reference.cli import entry

sys.exit(entry())
