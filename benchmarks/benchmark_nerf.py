"""The project's own NeRF path as the first entry of a relighting benchmark.

``python -m benchmarks.benchmark_nerf [--bench BENCH] [--seeds 0 1 2] [--markdown PAGE]``

1. the benchmark (`reference.benchmark`) of a scene nobody tuned on (default
   benchmarks/hidden_scene.toml, the quick preset's 3 lights x 2 colours, 60 training and 8
   evaluation views at 100 px), written once into ``--bench``;
2. per seed, a NeRF trained on ``BENCH/train`` alone (RGBA + labels; the default recipe, or
   ``--config``), the scene recovered from it (``relight fit``, the
   capture light's intensity given, as transforms_train.json states it), and each condition
   of conditions.json relit from the NeRF's own geometry (``exact``, prior ``none``) with the
   recovered specular and shininess and the condition's light, ambient and albedos;
3. every prediction scored by ``python -m validation.score --benchmark`` raw and under each
   alignment, and a control beside it: ``exact`` on the true scene's shapes (handed the
   answer), which measures the scorer and the truth's sampling, not a method.

Each step is the command a user runs, in a process of its own, so its seconds count
everything the user waits for (imports and kernel compiles included). The page gives every
seed and the spread (min / median / max) over them.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from benchmarks import results_page
from benchmarks.commands import run_module
from core.conditions import Condition
from core.scene import load_scene

ALIGNS = ("none", "scale", "channel", "median")


def sh(args: list[str], log: Path) -> float:
    """`benchmarks.commands.run_module` under this benchmark's name."""
    return run_module("benchmark_nerf", args, log)


def conditions(bench: Path) -> list[Condition]:
    return [Condition.from_json(c) for c in json.loads((bench / "conditions.json").read_text())]


def capture_view(bench: Path, work: Path) -> Path:
    """A folder holding only the capture (what a NeRF trainer may read)."""
    cap = work / "capture"
    cap.mkdir(parents=True, exist_ok=True)
    for name in ("transforms_train.json", "train"):
        link = cap / name
        if not link.exists():
            link.symlink_to((bench / name).resolve())
    return cap


def relight_all(scene_path: Path, geometry: str, prior: str, bench: Path, pred: Path,
                work: Path, k: int, log: Path) -> float:
    """Each condition relit from ``scene_path``'s materials into ``pred/<condition>``."""
    base = load_scene(scene_path)
    secs = 0.0
    for cond in conditions(bench):
        s = work / f"{pred.name}_{cond.name}.toml"
        s.write_text(cond.apply(base).to_toml())
        args = ["relight", "--scene", str(s), "--cameras", str(bench / "transforms_test.json"),
                "--method", "exact", "--geometry", geometry, "--out", str(pred / cond.name),
                "--supersample", str(k)]
        secs += sh(args + (["--prior", prior] if geometry != "analytic" else []), log)
    return secs


def score(bench: Path, pred: Path, out: Path, erode: int, log: Path) -> tuple[float, dict]:
    secs = sh(["validation.score", "--benchmark", str(bench), "--pred", str(pred), "--out",
               str(out), "--erode", str(erode), "--image-views", "2"], log)
    return secs, json.loads((out / "metrics.json").read_text())


def summary_of(meta: dict) -> dict[tuple[str, str, str], dict]:
    return {(s["component"], s["region"], s["align"]): s for s in meta["summary"]}


def seed_run(seed: int, args, bench: Path, work: Path) -> dict:
    done = work / f"seed{seed}.json"
    if args.reuse and done.is_file():
        got = json.loads(done.read_text())
        got["summary"] = {tuple(k.split("|")): v for k, v in got["summary"].items()}
        return got
    log = work / f"seed{seed}.log"
    log.write_text("")
    cap = capture_view(bench, work)
    ckpt = work / f"seed{seed}.pt"
    train = ["nerf", "train", "--data", str(cap), "--out", str(ckpt), "--steps",
             str(args.steps), "--budget-s", str(args.budget_s), "--seed", str(seed), "--quiet"]
    if args.config:
        train += ["--config", args.config]
    t_train = sh(train, log)
    light = json.loads((bench / "transforms_train.json").read_text())["light"]
    fit = work / f"fit{seed}.toml"
    t_fit = sh(["relight", "fit", "--ckpt", str(ckpt), "--data", str(cap), "--out", str(fit),
                "--intensity", *map(str, light["intensity"])], log)
    pred = work / f"pred{seed}"
    t_relight = relight_all(fit, f"nerf:{ckpt}", "none", bench, pred, work, args.supersample, log)
    t_score, meta = score(bench, pred, work / f"score{seed}", args.erode, log)
    out = {"seed": seed, "train_s": t_train, "fit_s": t_fit, "relight_s": t_relight,
           "score_s": t_score, "summary": summary_of(meta), "missing": meta["missing"],
           "load": results_page.loadavg()}
    done.write_text(json.dumps({**out, "summary": {"|".join(k): v for k, v in
                                                   out["summary"].items()}}, default=float))
    return out


def fmt(x: float) -> str:
    return "inf" if x == float("inf") else f"{x:.2f}"


def page(runs: list[dict], control: dict, args, n_cond: int, n_views: int) -> str:
    comps = ("composite", "diffuse", "specular", "shadow")
    lines = [
        f"The benchmark: `{args.scene}` (a scene no setting was tuned on), the conditions of "
        f"`{args.conditions}` ({n_cond} light x colour conditions), {args.train_views} training "
        f"views and {n_views} evaluation views at {args.res} px, each evaluation view at "
        f"least 5 degrees from every training view. Scored by `python -m validation.score "
        f"--benchmark` (PSNR on display values, pooled over every condition and view: the "
        f"PSNR of the mean MSE).",
        "",
        "What each row was given:",
        f"- **NeRF, prior none** (the entry): the capture only (RGBA + label PNGs, the "
        f"capture light's position and intensity) and conditions.json; NeRF `nerf train "
        f"--steps {args.steps}{' --config ' + args.config if args.config else ''}`, "
        f"bounds from the cameras; materials (specular, shininess) from `relight fit`; "
        f"relit by `exact` with the NeRF's own depth, normals, labels and transmittance.",
        "- **control: exact / analytic on the true scene**: handed the answer (the true "
        "shapes and materials); it measures the scorer and the truth's sampling only.",
        "",
        "## Raw and aligned, composite over the foreground (mask > 0)",
        "",
    ]
    rows = []
    for r in runs:
        s = r["summary"]
        cells = []
        for a in ALIGNS:
            got = s[("composite", "fg", a)]
            cells.append(fmt(got["psnr"]) + ("" if a == "none" else f" ({got['gain_db']:+.2f})"))
        rows.append([f"NeRF seed {r['seed']}", *cells,
                     fmt(s[("composite", "fg", "none")]["psnr_min"])])
    if len(runs) > 1:
        rows.append(["NeRF, min / median / max over seeds"] + [
            results_page.spread(r["summary"][("composite", "fg", a)]["psnr"] for r in runs)
            for a in ALIGNS] + [results_page.spread(
                r["summary"][("composite", "fg", "none")]["psnr_min"] for r in runs)])
    cs = control["summary"]
    rows.append(["control: exact / analytic (true scene)"] + [
        fmt(cs[("composite", "fg", a)]["psnr"]) for a in ALIGNS]
        + [fmt(cs[("composite", "fg", "none")]["psnr_min"])])
    lines.append(results_page.md_table(
        ["path", *(f"{a} (gain)" for a in ALIGNS), "worst image, raw"], rows))
    gains = [r["summary"][("composite", "fg", a)]["gain_db"] for r in runs for a in ALIGNS[1:]]
    lines += ["", f"Gain: the aligned PSNR minus the raw one (dB); over these seeds and "
              f"alignments it lies in [{min(gains):+.2f}, {max(gains):+.2f}] dB. An alignment "
              "undoes a global exposure or colour balance, not an error of geometry "
              "(normals, shadow edges).", "",
              "## Per component, raw and channel-aligned (foreground, pooled)", ""]
    rows = []
    for c in comps:
        vals = [(r["summary"][(c, "fg", "none")]["psnr"], r["summary"][(c, "fg", "channel")]
                 ["psnr"]) for r in runs if (c, "fg", "none") in r["summary"]]
        if not vals:
            continue
        rows.append([c, results_page.spread(v[0] for v in vals),
                     results_page.spread(v[1] for v in vals),
                     fmt(cs[(c, "fg", "none")]["psnr"])])
    lines.append(results_page.md_table(
        ["component", "NeRF raw (min / median / max)", "NeRF channel", "control raw"], rows))
    lines += ["", "`shadow` is a fraction, not radiance: every alignment scores it raw.", "",
              "## Seconds, each step as a user runs it (imports and compiles included)", ""]
    lines.append(results_page.md_table(
        ["seed", "train", "fit", f"relight ({n_cond} conditions)", "score"],
        [[r["seed"], f"{r['train_s']:.0f}", f"{r['fit_s']:.0f}", f"{r['relight_s']:.0f}",
          f"{r['score_s']:.1f}"] for r in runs]))
    lines += ["", f"Trainings ran {args.jobs} at a time on this machine; the load averages "
              "above include them. The entry as a whole (train, fit, relight, score): "
              + results_page.spread((r["train_s"] + r["fit_s"] + r["relight_s"] + r["score_s"]
                                     for r in runs), "{:.0f}") + " s over the seeds."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.benchmark_nerf", description=__doc__
                                .splitlines()[0])
    p.add_argument("--bench", default="out/bench/hidden", help="benchmark folder (written if "
                   "missing)")
    p.add_argument("--work", default="out/bench/nerf_entry", help="NeRFs, predictions, scores")
    p.add_argument("--scene", default="benchmarks/hidden_scene.toml")
    p.add_argument("--conditions", default="validation/presets/quick.toml")
    p.add_argument("--train-views", type=int, default=60)
    p.add_argument("--test-views", type=int, default=8)
    p.add_argument("--res", type=int, default=100)
    p.add_argument("--supersample", type=int, default=3)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--budget-s", type=float, default=3600.0, help="a cap on each training")
    p.add_argument("--config", default="", help="a NeRF config file (default: none, the "
                   "default recipe)")
    p.add_argument("--erode", type=int, default=2)
    p.add_argument("--jobs", type=int, default=2, help="seeds trained at once")
    p.add_argument("--markdown", metavar="PAGE", help="write the results page here")
    p.add_argument("--reuse", action="store_true", help="take a seed's figures from an "
                   "earlier run's WORK/seed<S>.json instead of training it again")
    args = p.parse_args(argv)
    stamp = results_page.start("benchmarks.benchmark_nerf", sys.argv[1:] if argv is None
                               else argv)
    bench, work = Path(args.bench), Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    if not (bench / "conditions.json").is_file():
        sh(["reference", "benchmark", "--scene", args.scene, "--conditions", args.conditions,
            "--train-views", str(args.train_views), "--test-views", str(args.test_views),
            "--res", str(args.res), "--out", str(bench), "--supersample", str(args.supersample)],
           work / "bench.log")
    with ThreadPoolExecutor(args.jobs) as ex:
        runs = list(ex.map(lambda s: seed_run(s, args, bench, work), args.seeds))
    log = work / "control.log"
    log.write_text("")
    relight_all(Path(args.scene), "analytic", "", bench, work / "pred_control", work,
                args.supersample, log)
    _, control = score(bench, work / "pred_control", work / "score_control", args.erode, log)
    control = {"summary": summary_of(control)}
    n_views = len(json.loads((bench / "transforms_test.json").read_text())["frames"])
    body = page(runs, control, args, len(conditions(bench)), n_views)
    print(body)
    if args.markdown:
        results_page.write_page(args.markdown, "The NeRF path on the relighting benchmark",
                                stamp, body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
