"""Validation harness: the matrix lights x colours x views against Mitsuba, per-component
PSNR/SSIM, speed against accuracy, stability sweeps and an HTML report.

    python validation/run_matrix.py --preset quick --out out/quick

Modules: `config` (the matrix TOML), `metrics` (PSNR/SSIM per component and region),
`backend` (the only place that calls reference/relight/nerf), `cache` (verified build
products), `store` (resumable per-cell results), `training`, `matrix`, `speed`, `sweeps`,
`pipeline` (the whole run), `warmup`, `outputs`, `summary`, `figures`, `images`, `report`.
"""
