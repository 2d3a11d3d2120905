"""Reading and writing: logs, trajectories, rigs, clouds, grids; every write is atomic."""

from __future__ import annotations
