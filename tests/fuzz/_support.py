"""Shared pieces of the fuzz suite: settings (derandomised, scalable) and the property itself.

Every fuzz test is derandomised (hypothesis derives its choices from the test's name), keeps
no example database and has no deadline, so a run in CI does the same cases every time.
``LASERMAP_FUZZ_SCALE`` multiplies every test's number of cases: the suite runs with 1
(about 10,000 cases), the release check with 20 (see tests/fuzz/README.md).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from typing import Any, TypeVar

from hypothesis import HealthCheck, settings

from lasermap_cli.errors import LasermapError

T = TypeVar("T")

#: multiplies every fuzz test's max_examples (release check: LASERMAP_FUZZ_SCALE=20)
SCALE = float(os.environ.get("LASERMAP_FUZZ_SCALE", "1"))


def fuzz_settings(examples: int) -> settings:
    """Hypothesis settings of one fuzz test: ``examples`` cases times `SCALE`, derandomised."""
    return settings(
        max_examples=max(1, round(examples * SCALE)),
        derandomize=True,
        database=None,
        deadline=None,
        print_blob=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


def result_or_domain_error(call: Callable[[], T]) -> T | LasermapError:
    """The property of every fuzz test: ``call()`` returns, or raises a `LasermapError` whose
    message is one non-empty line. Any other exception fails the test, and so does a Python
    warning (it would reach a user's terminal as a second, raw line)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            return call()
        except LasermapError as err:
            check_message(err)
            return err


def check_message(err: LasermapError) -> None:
    text = str(err)
    assert text.strip(), f"{type(err).__name__} without a message"
    assert "\n" not in text.strip(), f"{type(err).__name__} over several lines: {text!r}"


def consume(iterable: Any) -> list[Any]:
    """Every item of a (lazy) iterator, so that decoding errors happen inside the property."""
    return list(iterable)
