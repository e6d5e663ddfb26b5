"""The tiny matrix configuration of the real-pipeline tests (tests/test_validation_thresholds.py,
tests/test_browser.py): 32x32 pixels, supersample 2, one view, two lights x three sphere
colours, a small NeRF trained for a 10 s wall-clock budget. ``{cache}``: the cache folder."""

CONFIG = """
[matrix]
resolution = 32
supersample = 2
views = 1
grid_cells = 6
geometries = ["analytic", "oracle", "nerf"]
priors = ["shapes", "none"]
cache_dir = "{cache}"
[[lights]]
name = "report"
position = [0.0, 2.5, 1.5]
[[lights]]
name = "zenith"
position = [0.0, 0.0, 5.0]
[[colours]]
name = "yellow"
albedo = [0.8, 0.7, 0.05]
[[colours]]
name = "blue"
albedo = [0.1, 0.25, 0.8]
[[colours]]
name = "red"
albedo = [0.85, 0.1, 0.1]
[training]
views = 16
resolution = 32
budget_s = 10
[training.nerf]
res = 48
coarse_levels = 1
upsample_at = [0.3]
[speed]
spp = [1, 4]
[sweeps]
enabled = false
"""
