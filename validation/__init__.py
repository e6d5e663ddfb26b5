"""Validation harness: the matrix lights x colours x views against Mitsuba, per-component
PSNR/SSIM, speed against accuracy, stability sweeps and an HTML report.

    python validation/run_matrix.py --preset quick --out out/quick
    python validation/run_matrix.py --preset medium --workers 2          # local Dask cluster
    python validation/run_matrix.py --preset full --scheduler tcp://HOST:8786

One pipeline, in the order a run goes through it:
``config`` (the matrix configuration) -> ``cases`` (every case: the matrix's cells with their
recovered cases, the sweeps, the speed cell; what a scene takes; the only module that edits a
scene for a case) -> ``sources`` (the NeRFs and the scenes fitted from them, each source in a
process of its own, cached in ``store``) -> ``evaluate`` (one cell: the truth once, every case
relit and measured by ``metrics`` over the ``regions``; each view's geometry once, under a
lock; Mitsuba's own speed series) run by ``executors`` (serial or Dask, resumed from
``store``; the one warm-up that compiles the kernels ahead of the cells) -> ``outputs/``
(tables, figures, pictures and the pages, from Jinja templates). ``pipeline`` strings them
together, ``run_matrix`` is the command, and ``backend`` is the only module that calls
reference, relight and nerf. ``score`` (with ``score_io`` and ``align``) scores anyone's
renders with the same ``metrics``.

On a cluster: start ``dask scheduler`` and, on every machine, ``dask worker tcp://HOST:8786
--nthreads 1`` from the repository root (``PYTHONPATH`` = the root) on a file system shared
with the run's ``--out`` and ``cache_dir``; then pass ``--scheduler tcp://HOST:8786``.
"""
