"""What a run writes: tables (``metrics.csv``, ``sweeps.csv``, ``metrics.json``), figures,
report images and ``report.html``, and the scorer's page. Every page is a Jinja template
under ``templates/`` rendered with one environment (`validation.outputs.report.env`).
Imports run one way: ``score_page`` -> ``report`` -> ``figures``, ``gallery`` -> ``tables``;
nothing here imports the pipeline (the pipeline asks ``gallery.picks`` which cells the
report opens on)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from validation.config import MatrixConfig


def write_outputs(results: dict[str, Any], cfg: MatrixConfig, out: Path) -> None:
    from validation.outputs.report import write_report
    from validation.outputs.tables import write_tables

    write_tables(results, out)
    write_report(results, cfg, out)
