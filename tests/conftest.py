"""Shared test fixtures: every Warp test runs once per Warp device on this machine."""

from __future__ import annotations

import os

import pytest

# A per-run kernel cache keeps parallel or repeated runs from sharing half-written modules.
os.environ.setdefault("WARP_CACHE_PATH", os.path.join(os.path.dirname(__file__), "..", ".warpcache"))

import warp as wp

from warpbump import _warp

_warp.init()
DEVICES = _warp.device_names()


@pytest.fixture(params=DEVICES)
def device(request) -> str:
    """A Warp device alias ("cpu", "cuda:0", ...): tests taking it run on each device."""
    return request.param


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(12345)


def pytest_report_header(config):
    return f"warp {wp.__version__}; devices: {', '.join(DEVICES)}"
