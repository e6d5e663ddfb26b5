"""The one error type of the scene fit: a degenerate or bad input, said in one line."""

from __future__ import annotations


class FitError(ValueError):
    """The fit cannot give a trustworthy number; the message names the field and why."""
