"""Helpers for the CAN tests: each test gets its own virtual channel, so tests never hear each
other's frames."""

from __future__ import annotations

import itertools
import os

import pytest

_channels = itertools.count()

#: the host's wait for the node's first answer in the tests where no node is on the bus [s]
#: (rigctl's own is ANSWER_TIMEOUT_S, 2 s: nothing answers sooner for being waited on longer)
NO_ANSWER_S = 0.2


@pytest.fixture
def channel() -> str:
    return f"rigctl-test-{os.getpid()}-{next(_channels)}"


def relaxed_rig():
    """The prototype rig with 1 s CAN watchdogs instead of 100 ms.

    Node and host share one process (and, in the test suite, two cores with everything else),
    so a busy interpreter can delay either side by more than 100 ms; a real gateway does not
    share the host's interpreter. Tests of something other than the watchdogs use this; the
    watchdog tests use the default 100 ms and measure it."""
    import dataclasses

    from rigctl.rig.config import load_rig

    base = load_rig()
    return dataclasses.replace(base, can=dataclasses.replace(base.can, watchdog_s=1.0))
