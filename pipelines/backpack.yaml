# Backpack rig: a horizontal 2D profiler and a self-rotating 3D scanner, carried by a person.
# Each stage's parameters default to configs/<stage>.yaml; name here only what this rig changes.
# `lasermap config show --pipeline backpack` prints the effective values.
description: profiler + self-rotating 3D scanner (slam2d → unwind → calibrate → refine → export)
stages:
  slam2d: {}
  unwind: {}
  calibrate: {}
  refine: {}
  export:
    dynamic_removal: true  # people out of the navigation map (and a point per cell suffices)
