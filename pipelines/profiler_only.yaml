# Only a horizontal 2D profiler: the planar trajectory and the 2D occupancy map.
description: 2D map and trajectory from the horizontal profiler (slam2d)
stages:
  slam2d: {}
