import sys

from relight.cli import entry

sys.exit(entry())
