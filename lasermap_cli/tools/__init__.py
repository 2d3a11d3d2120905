"""Command work outside the pipeline: each module carries out one command's files-to-files job.

It reads the inputs through `lasermap_cli.io`, runs a domain algorithm and writes the outputs
atomically, as a stage does, but it is not a stage of `lasermap run`. Only the commands and
tests import these modules; the domain never does (tests/test_layers.py).

- `rgbd`: `lasermap depth2scan` (a log's depth images → virtual scans, the log copied with them)
- `colorize`: `lasermap colorize` (a run's cloud and trajectory + colour images → RGB cloud)
- `surfel_map`: `lasermap surfel-map` (a cloud → surfels, optionally a navigation map)
- `localization`: `lasermap localize` (a log + a surfel map → the localised trajectory)
"""
