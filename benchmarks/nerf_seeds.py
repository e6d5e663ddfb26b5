"""The NeRF path over captures and training seeds, on a scene nobody tuned on: the default
recipe with a wall-clock cap, trained on RGBA + label PNGs only, relit on unseen views
against Mitsuba.

    python -m benchmarks.nerf_seeds [--scene benchmarks/hidden_scene.toml] \
        [--captures 0 1 2] [--seeds 0 1 2 3 4] [--budget-s 120] [--jobs 2] \
        [--config RECIPE.toml] [--markdown PAGE] [--reuse]

1. per capture C, once: ``python -m reference dataset --scene SCENE --views 60 --res 100
   --seed C`` (48 training views; `--views`, `--res`), under ``--work``: the capture's seed
   places its cameras, so captures differ in their views as two shoots of one scene would;
2. per capture and seed, ``python -m nerf train --data D --out M --seed S --budget-s B
   --quiet``: the default recipe (no flags: `nerf.config`), or ``--config RECIPE`` (a candidate
   read beside it: its checkpoints are named after the file, the captures are shared), bounds
   from the cameras, no depth, no scene file; ``--jobs`` of them at once (a trainer keeps one
   core busy), each in a process of its own, so its seconds count what a user waits for. The cap
   binds (the default recipe's schedule is driven by the budget), so the steps reached follow
   the machine's load: the page gives both;
3. per NeRF, after every training has ended, `benchmarks.nerf_relight`'s evaluation: 4 views
   each at least 5 and at most 15 degrees from the nearest training view, 3 new lights and a
   new sphere colour, k = 2, relit by ``exact`` with prior ``none`` (the NeRF's own depth,
   normals, labels and transmittance: nothing from the scene file) and, as a control handed
   the scene's shapes, prior ``shapes``; beside them the capture check
   (`relight.consistency.capture_check`, what ``python -m relight check`` tells a user who
   has no truth) and its verdict.

The page gives each NeRF (capture, seed, steps, seconds trained, load average at its end)
and min / median / max over them, with the targets the NeRF path is held to (`TARGETS`)
beside them.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from benchmarks import results_page
from benchmarks.commands import run_module

HIDDEN = "benchmarks/hidden_scene.toml"  # the default scene: nothing was tuned on it
# prior none, on every NeRF: pooled composite, the worst view's composite, the shadow (dB)
TARGETS = {"composite": 36.0, "worst": 34.0, "shadow": 27.0}
COLUMNS = ("composite", "worst", "diffuse", "shadow")


def sh(args: list[str], log: Path) -> float:
    """`benchmarks.commands.run_module` under this benchmark's name."""
    return run_module("nerf_seeds", args, log)


def train(capture: int, seed: int, args, data: Path, work: Path) -> dict:
    """Train seed ``seed`` on ``data`` (or, with ``--reuse``, take its checkpoint from an
    earlier run)."""
    name = f"seed{seed}" + (f"-{Path(args.config).stem}" if args.config else "")
    ckpt = work / f"{name}.pt"
    done = work / f"{name}.json"
    if args.reuse and ckpt.is_file() and done.is_file():
        return json.loads(done.read_text())
    log = work / f"{name}.log"
    log.write_text("")
    recipe = ["--config", args.config] if args.config else []
    secs = sh(["nerf", "train", "--data", str(data), "--out", str(ckpt), "--seed", str(seed),
               "--budget-s", f"{args.budget_s:g}", *recipe, "--quiet"], log)
    got = {"capture": capture, "seed": seed, "ckpt": str(ckpt), "data": str(data),
           "wall_s": secs, "load": results_page.loadavg()}
    done.write_text(json.dumps(got))
    return got


def evaluate(run: dict, args) -> dict:
    """`benchmarks.nerf_relight`'s rows for prior none and shapes of one checkpoint, and
    the capture check over its training views."""
    import nerf
    from benchmarks.nerf_relight import Views, conditions, relight_views, unseen_cameras
    from core.cameras import load_cameras
    from core.scene import load_scene
    from nerf.data import load_split
    from relight.consistency import capture_check
    from relight.geometry import parse_geometry

    scene = load_scene(args.scene)
    cams = unseen_cameras(load_cameras(Path(run["data"]) / "transforms_train.json"),
                          args.eval_views, args.eval_res)
    src = parse_geometry(f"nerf:{run['ckpt']}")
    src.check("none")
    stats = nerf.checkpoint.read_checkpoint(Path(run["ckpt"]))["stats"]
    v = Views(scene, conditions(scene), [c for c, _ in cams], args.k, src)
    split = load_split(Path(run["data"]), "train")
    check = capture_check(src, scene, split.cameras, split.display, split.alpha, k=args.k)
    return {**run, "steps": int(stats["steps"]), "train_s": float(stats["seconds"]),
            "angles": [a for _, a in cams], "check": check.psnr,
            "verdict": check.verdict.split(":")[0],
            "none": relight_views(v, "none"), "shapes": relight_views(v, "shapes")}


def page(runs: list[dict], args) -> str:
    angles = [a for r in runs for a in r["angles"]]
    name = {id(r): f"{r['capture']}/{r['seed']}" for r in runs}
    recipe = (f" --config {args.config}`, a candidate recipe (not the default)" if args.config
              else "`, the default recipe")
    lines = [
        f"The scene: `{args.scene}`"
        f"{', which no NeRF or relight setting was tuned on' if args.scene == HIDDEN else ''}"
        f". Captures: "
        f"`python -m reference dataset --views {args.views} --res {args.res} --seed C` for C "
        f"in {', '.join(map(str, args.captures))} (the seed places the cameras; 80 % of the "
        f"views train). Each NeRF: `python -m nerf train --seed S --budget-s "
        f"{args.budget_s:g}{recipe}, {args.jobs} trained at once, on RGBA and "
        f"label PNGs only (no depth, no scene file, bounds from the cameras). Evaluation, per "
        f"capture: {args.eval_views} views at {args.eval_res} px, k = {args.k}, "
        f"{min(angles):.1f}-{max(angles):.1f} degrees from the nearest training view; 3 new "
        f"lights and a new sphere colour under the first (`benchmarks.nerf_relight`), against "
        f"Mitsuba; PSNR on display values pooled over views x conditions (the worst view's "
        f"pooled over its conditions), shadow as it is.",
        "",
        "What each path was given:",
        "- **prior none**: the NeRF's own depth, normals, labels and transmittance; nothing "
        "from the scene file but the materials of the relit condition.",
        "- **control: prior shapes**: handed the scene's shapes (the NeRF's depth snapped "
        "onto them).",
        "- **capture check** (`python -m relight check`, no truth): the training views relit "
        "under the capture's light against their own PNGs, pooled, and its verdict: what a "
        "user without the truth is told.",
        "",
        "## Each NeRF",
        "",
        results_page.md_table(
            ["capture / seed", "steps", "trained (s)", "command (s)", "load at its end",
             *[f"none: {c}" for c in COLUMNS], "control shapes: composite",
             "capture check", "verdict"],
            [[name[id(r)], r["steps"], f"{r['train_s']:.0f}", f"{r['wall_s']:.0f}",
              r["load"].split()[0], *[f"{r['none'][c]:.2f}" for c in COLUMNS],
              f"{r['shapes']['composite']:.2f}", f"{r['check']:.2f}", r["verdict"]]
             for r in runs]),
        "",
        "## Over every capture and seed",
        "",
        results_page.md_table(
            ["prior none", "min / median / max", "target (every NeRF)",
             "capture / seed below it"],
            [[c, results_page.spread(r["none"][c] for r in runs),
              f"{TARGETS[c]:.0f}" if c in TARGETS else "-",
              (", ".join(name[id(r)] for r in runs if r["none"][c] < TARGETS[c]) or "none")
              if c in TARGETS else "-"] for c in COLUMNS]),
        "",
        f"Training: {results_page.spread((r['steps'] for r in runs), '{:.0f}')} steps in "
        f"{results_page.spread((r['train_s'] for r in runs), '{:.0f}')} s (min / median / "
        f"max); the whole command, process start and dataset read included, "
        f"{results_page.spread((r['wall_s'] for r in runs), '{:.0f}')} s.",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.nerf_seeds",
                                description=__doc__.splitlines()[0])
    p.add_argument("--scene", default=HIDDEN)
    p.add_argument("--captures", type=int, nargs="+", default=[0, 1, 2],
                   help="dataset seeds: where each capture's cameras are")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--budget-s", type=float, default=120.0, help="each training's cap")
    p.add_argument("--views", type=int, default=60, help="dataset views")
    p.add_argument("--res", type=int, default=100, help="dataset resolution")
    p.add_argument("--eval-views", type=int, default=4)
    p.add_argument("--eval-res", type=int, default=100)
    p.add_argument("--k", type=int, default=2)
    p.add_argument("--jobs", type=int, default=2, help="NeRFs trained at once")
    p.add_argument("--config", metavar="RECIPE.toml",
                   help="train this recipe (`nerf train --config`) instead of the default")
    p.add_argument("--work", default=".cache/benchmarks/nerf_seeds")
    p.add_argument("--markdown", metavar="PAGE", help="write the results page here")
    p.add_argument("--reuse", action="store_true", help="take a seed's checkpoint from an "
                   "earlier run in WORK instead of training it again")
    args = p.parse_args(argv)
    for name in ("budget_s", "views", "res", "eval_views", "eval_res", "k", "jobs"):
        if not getattr(args, name) > 0:
            print(f"--{name.replace('_', '-')}: expected a positive number, got "
                  f"{getattr(args, name)}", file=sys.stderr)
            return 2
    for name in ("scene", "config"):
        if getattr(args, name) is not None and not Path(getattr(args, name)).is_file():
            print(f"--{name}: no such file: {getattr(args, name)}", file=sys.stderr)
            return 2
    for name in ("captures", "seeds"):
        got = getattr(args, name)
        if len(set(got)) != len(got) or min(got) < 0:
            print(f"--{name}: each once, none negative, got {got}", file=sys.stderr)
            return 2
    stamp = results_page.start("benchmarks.nerf_seeds", sys.argv[1:] if argv is None else argv)
    jobs = []
    for c in args.captures:
        work = Path(args.work) / f"{Path(args.scene).stem}-{args.views}x{args.res}-views{c}"
        work.mkdir(parents=True, exist_ok=True)
        data = work / "data"
        if not (data / "transforms_train.json").is_file():
            sh(["reference", "dataset", "--scene", args.scene, "--views", str(args.views),
                "--res", str(args.res), "--seed", str(c), "--out", str(data)],
               work / "dataset.log")
        jobs += [(c, s, data, work) for s in args.seeds]
    with ThreadPoolExecutor(args.jobs) as ex:
        trained = list(ex.map(lambda j: train(j[0], j[1], args, j[2], j[3]), jobs))
    runs = []
    for run in trained:
        runs.append(evaluate(run, args))
        r = runs[-1]
        print(f"capture {r['capture']} seed {r['seed']}: {r['steps']} steps in "
              f"{r['train_s']:.0f} s; prior none "
              + ", ".join(f"{c} {r['none'][c]:.2f}" for c in COLUMNS), flush=True)
    body = page(runs, args)
    print(body)
    if args.markdown:
        results_page.write_page(args.markdown, "The NeRF path over captures and seeds", stamp,
                                body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
