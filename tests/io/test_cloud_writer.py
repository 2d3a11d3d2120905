"""CloudWriter after its block: a writer is done with once the file is in place."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lasermap_cli.cloud import Cloud
from lasermap_cli.errors import ExportError
from lasermap_cli.io.clouds import CLOUD_FORMATS, CloudWriter, read_cloud


@pytest.mark.parametrize("fmt", CLOUD_FORMATS)
def test_write_after_the_block_is_an_error(tmp_path: Path, fmt: str) -> None:
    cloud = Cloud.from_xyz(np.random.default_rng(0).uniform(-5.0, 5.0, (300, 3)))
    path = tmp_path / f"c.{fmt}"
    writer = CloudWriter(path)
    with writer:
        writer.write(cloud)
    with pytest.raises(ExportError, match=r"CloudWriter\.write outside its 'with' block"):
        writer.write(cloud)
    assert len(read_cloud(path)) == len(cloud)
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no temporary left
