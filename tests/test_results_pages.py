"""The results pages' stamp (`benchmarks.results_page`) and the README's generated headline
table (`scripts.readme_table`): on a tiny fake metrics.csv the table is generated, only the
block between the markers is replaced, and a missing marker is one line naming the file,
exit 2. Nothing here times anything."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks import results_page
from scripts import readme_table

ROOT = Path(__file__).resolve().parent.parent
COLUMNS = ("light", "colour", "view", "method", "geometry", "prior", "component", "region",
           "psnr", "ssim", "seconds", "mse")


def write_metrics(path: Path) -> Path:
    """Two cells (one light, one colour, two views) of three cases; the composite's MSEs are
    1e-3 and 1e-5 for ``exact/nerf/none`` (pooled: 10 log10(1 / 5.05e-4) = 32.97 dB, worst
    30.0 dB) and 1e-7 for ``exact/analytic/shapes`` (70.0 dB)."""
    cases = {("exact", "analytic", "shapes"): (1e-7, 1e-7),
             ("exact", "nerf", "none"): (1e-3, 1e-5),
             ("approx", "nerf", "shapes"): (1e-2, 1e-2)}
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for (method, geometry, prior), mses in cases.items():
            for view, mse in zip(("v000", "v001"), mses, strict=True):
                for component, region in (("composite", "all"), ("composite", "sphere"),
                                          ("diffuse", "all")):
                    w.writerow({"light": "report", "colour": "yellow", "view": view,
                                "method": method, "geometry": geometry, "prior": prior,
                                "component": component, "region": region,
                                "psnr": repr(10 * math.log10(1 / mse)), "ssim": "0.9",
                                "seconds": "0.01", "mse": repr(mse)})
    return path


README = """# Title

Text before, kept.
<!-- headline:begin -->
an old table
<!-- headline:end -->
Text after, kept too.
"""


def test_stamp_holds_date_commit_machine_load_and_command(tmp_path):
    stamp = results_page.start("benchmarks.example", ["--markdown", "docs/results/x.md"])
    assert stamp.command == "python -m benchmarks.example --markdown docs/results/x.md"
    assert stamp.date.endswith("UTC") and stamp.date[:2] == "20"
    assert stamp.commit == "unknown" or len(stamp.commit.split("+")[0]) >= 7
    assert "cores" in stamp.machine and "RAM" in stamp.machine and "GPU" in stamp.machine
    out = results_page.write_page(tmp_path / "sub" / "x.md", "Example", stamp,
                                  results_page.md_table(["a", "b"], [[1, "x|y"]]))
    text = out.read_text()
    assert text.startswith("# Example\n")
    for needle in (stamp.date, stamp.commit, stamp.machine, stamp.command,
                   f"{stamp.load_start} at the start", "| 1 | x\\|y |"):
        assert needle in text, needle
    assert stamp.load_end and f"{stamp.load_end} at the end" in text
    assert not [p for p in out.parent.iterdir() if p.name != "x.md"]  # no temporary left


def test_spread_is_min_median_max():
    assert results_page.spread([3.0, 1.0, 2.0, 10.0]) == "1.00 / 2.50 / 10.00"
    assert results_page.spread([], "{:.1f}") == "-"


def test_git_commit_without_git_is_unknown(tmp_path):
    assert results_page.git_commit(tmp_path) == "unknown"


def test_headline_pools_the_cells_and_keeps_the_worst(tmp_path):
    rows = readme_table.read_rows(write_metrics(tmp_path / "metrics.csv"))
    table = readme_table.headline(rows).splitlines()
    assert table[0] == "| method | geometry | `shapes` | `none` |"
    body = table[2:]
    assert body[0] == "| `exact` | analytic | 70.0 / 70.0 |  |"
    assert body[1] == "| `exact` | nerf |  | 33.0 / 30.0 |"
    assert body[2] == "| `approx` | nerf | 20.0 / 20.0 |  |"
    assert len(body) == 3


def test_readme_block_replaced_and_the_rest_kept(tmp_path):
    metrics = write_metrics(tmp_path / "metrics.csv")
    readme = tmp_path / "README.md"
    readme.write_text(README)
    readme.chmod(0o644)
    page = tmp_path / "results" / "matrix.md"
    assert readme_table.entry(["--metrics", str(metrics), "--readme", str(readme),
                               "--page", str(page)]) == 0
    text = readme.read_text()
    assert readme.stat().st_mode & 0o777 == 0o644  # the mode kept, not the temporary's 0600
    before, rest = text.split("<!-- headline:begin -->\n")
    block, after = rest.split("<!-- headline:end -->")
    assert before == "# Title\n\nText before, kept.\n"
    assert after == "\nText after, kept too.\n"
    assert "an old table" not in block
    assert "| `exact` | nerf |  | 33.0 / 30.0 |" in block
    assert f"python -m scripts.readme_table --metrics {metrics} --readme {readme}" in block
    again = readme_table.entry(["--metrics", str(metrics), "--readme", str(readme)])
    assert again == 0 and readme.read_text() == text  # idempotent
    doc = page.read_text()
    assert doc.startswith("# The quick matrix\n") and "| `exact` | nerf |  | 33.0 / 30.0 |" in doc
    assert "2 cells" in doc and "sphere" in doc


@pytest.mark.parametrize("text", [README.replace("<!-- headline:end -->\n", ""),
                                  README.replace("<!-- headline:begin -->\n", ""),
                                  "no markers at all\n"], ids=["no end", "no begin", "none"])
def test_missing_marker_is_one_line_naming_the_file_exit_2(tmp_path, text):
    metrics = write_metrics(tmp_path / "metrics.csv")
    readme = tmp_path / "README.md"
    readme.write_text(text)
    r = subprocess.run([sys.executable, "-m", "scripts.readme_table", "--metrics", str(metrics),
                        "--readme", str(readme)], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(readme) in lines[0] and "marker" in lines[0], r.stderr
    assert readme.read_text() == text  # untouched


def test_missing_metrics_or_column_exit_2(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text(README)
    assert readme_table.entry(["--metrics", str(tmp_path / "none.csv"), "--readme",
                               str(readme)]) == 2
    bad = tmp_path / "bad.csv"
    bad.write_text("light,colour\nreport,yellow\n")
    assert readme_table.entry(["--metrics", str(bad), "--readme", str(readme)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "none.csv" in err[0] and "no column" in err[1], err
    assert readme.read_text() == README


def _seed_run(capture: int, seed: int, shadow: float) -> dict:
    none = {"composite": 37.0, "worst": 35.0, "diffuse": 36.0, "shadow": shadow}
    return {"capture": capture, "seed": seed, "steps": 9000 + seed, "train_s": 120.0,
            "wall_s": 131.0, "load": "2.00 1.50 1.00", "angles": [6.0, 12.5 - capture],
            "none": none, "shapes": {**none, "composite": 44.0}, "check": 36.5,
            "verdict": "landed"}


def test_seeds_page_names_each_nerf_below_a_target():
    """`benchmarks.nerf_seeds.page`: every NeRF's row, the spread over all of them, and the
    captures / seeds below each target; a NeRF above every target is named under none."""
    import argparse

    from benchmarks.nerf_seeds import TARGETS, page

    args = argparse.Namespace(scene="benchmarks/hidden_scene.toml", views=60, res=100,
                              budget_s=120.0, jobs=2, eval_views=2, eval_res=100, k=2,
                              captures=[0, 1], config=None)
    t = TARGETS["shadow"]
    body = page([_seed_run(0, 0, t - 2.0), _seed_run(0, 1, t + 1.0), _seed_run(1, 4, t - 0.5)],
                args)
    rows = {line.split("|")[1].strip(): line for line in body.splitlines()
            if line.startswith("| ")}
    cells = rows["shadow"].split("|")
    assert cells[2].strip() == f"{t - 2:.2f} / {t - 0.5:.2f} / {t + 1:.2f}"
    assert cells[4].strip() == "0/0, 1/4"
    assert rows["composite"].split("|")[4].strip() == "none"  # 37 >= 36 on every NeRF
    assert rows["diffuse"].split("|")[3].strip() == "-"  # no target
    assert "6.0-12.5 degrees" in body and "--budget-s 120" in body and "in 0, 1" in body
    assert "no NeRF or relight setting was tuned on" in body  # the hidden scene
    args.scene = "benchmarks/nerf_scene.toml"  # the tuning scene is not called untuned
    assert "tuned on" not in page([_seed_run(0, 0, t)], args)
    assert all(n in rows for n in ("0/0", "0/1", "1/4"))  # one row per NeRF
    assert "the default recipe" in body
    args.config = "cand.toml"  # a candidate is named, and not called the default
    other = page([_seed_run(0, 0, t)], args)
    assert "--config cand.toml`, a candidate" in other and "the default recipe" not in other
