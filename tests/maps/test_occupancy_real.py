"""The grazing rule on real data: the Intel Research Lab log's two halves, mapped apart on the
log's reference poses, agree more with it than without it (tests/maps/real_halves.py).

Skipped when ``../shared/data/carmen`` (the shared real logs) is absent.
"""

from __future__ import annotations

import pytest

from tests.maps.real_halves import CARMEN, half_maps

LOG = CARMEN / "intel-corrected.log.gz"

pytestmark = pytest.mark.skipif(
    not LOG.is_file(), reason=f"the shared real CARMEN logs are absent ({LOG} not found)"
)


def test_the_halves_of_a_real_walk_agree_more_when_misses_stop_short_of_the_wall() -> None:
    old, new = half_maps(LOG, (0.0, None))
    for key in ("recall_seen_first_vs_second", "recall_seen_second_vs_first"):
        assert new[key] >= old[key] + 0.02, (key, old[key], new[key])  # walls kept
    for key in ("precision_first_vs_second", "precision_second_vs_first"):
        assert new[key] >= old[key], (key, old[key], new[key])  # none invented
    assert new["iou_occupied_tolerant"] > old["iou_occupied_tolerant"]
