"""lasermap: offline mobile laser mapping from ROS logs.

The public API for scripts is re-exported here as it lands; every stage is a
plain function over arrays and small records, with the I/O in `lasermap_cli.io`.
"""

from __future__ import annotations

import logging

from lasermap_cli.errors import LasermapError

__version__ = "0.1.0"
__all__ = ["LasermapError", "__version__"]

logging.getLogger(__name__).addHandler(logging.NullHandler())
