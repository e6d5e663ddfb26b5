"""Validation harness: the matrix lights x colours x views against Mitsuba, per-component
PSNR/SSIM, speed against accuracy, stability sweeps and an HTML report.

    python validation/run_matrix.py --preset quick --out out/quick
    python validation/run_matrix.py --preset medium --workers 2          # local Dask cluster
    python validation/run_matrix.py --preset full --scheduler tcp://HOST:8786

One pipeline, imports one way:
``run_matrix`` -> ``pipeline`` -> ``executors`` (serial or Dask; resume from ``store``) ->
``evaluate`` (one cell: truth once, every case relit and measured) -> ``cases`` (every case,
built once: scene, camera, k, geometry, prior, method; the sweeps' grids in ``sweeps``),
``geometry`` (per-view depth, normals and their errors, built once under a lock) and
``backend`` (the only module that calls reference, relight and nerf) -> ``config``,
``metrics`` (``ssim``: scikit-image's SSIM, fused). ``training`` and ``cache`` build the
NeRFs once; ``recovery`` fits the scene from each once (``relight fit``, ``[fit]``) and adds
the ``recovered:<source>`` cases; ``speed`` is Mitsuba's own spp curve; ``outputs/`` writes
the tables, figures, images and report and imports nothing above it.

On a cluster: start ``dask scheduler`` and, on every machine, ``dask worker tcp://HOST:8786
--nthreads 1`` from the repository root (``PYTHONPATH`` = the root) on a file system shared
with the run's ``--out`` and ``cache_dir``; then pass ``--scheduler tcp://HOST:8786``.
"""
