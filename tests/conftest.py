"""Shared test fixtures: every Warp test runs once per Warp device on this machine.

No silent skips: a skipped test (``pytest.skip``, ``skipif``, ``importorskip``, in the test or
in a fixture) makes the session exit non-zero, with a "disallowed skips" section listing each one
and its reason, unless the skip is about the machine's hardware and the test says so:

- ``@pytest.mark.cuda`` (needs CUDA hardware) may skip on a machine without CUDA;
- ``@pytest.mark.no_cuda`` (needs a machine without CUDA) may skip on a machine with CUDA.

A marked test that skips on the other kind of machine is a disallowed skip too. Whole-module
skips (``importorskip`` or ``skip(allow_module_level=True)`` at import time) are always
disallowed: mark the tests instead. ``xfail`` is not a skip.
"""

from __future__ import annotations

import os
import sys

import pytest

# A per-run kernel cache keeps parallel or repeated runs from sharing half-written modules.
os.environ.setdefault("WARP_CACHE_PATH", os.path.join(os.path.dirname(__file__), "..", ".warpcache"))

import warp as wp

from warpbump.runtime.device import device_names, init_warp

# tests/ on sys.path, whatever pytest's import mode: the tests import `oracles.*` from here.
_TESTS = os.path.dirname(os.path.abspath(__file__))
if _TESTS not in sys.path:
    sys.path.insert(0, _TESTS)

init_warp()
DEVICES = device_names()
HAS_CUDA = wp.is_cuda_available()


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


# ============================================================================ no silent skips
_ALLOWED = ("allowed_skip", True)  # a user property on allowed skips' reports (survives xdist)


def _skip_allowed(item) -> bool:
    if item.get_closest_marker("cuda") is not None and not HAS_CUDA:
        return True
    return item.get_closest_marker("no_cuda") is not None and HAS_CUDA


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    report = yield
    if report.skipped and not hasattr(report, "wasxfail"):
        if _skip_allowed(item):
            report.user_properties.append(_ALLOWED)
        elif item.get_closest_marker("cuda") or item.get_closest_marker("no_cuda"):
            note = f"marked cuda/no_cuda, but this machine {'has' if HAS_CUDA else 'has no'} CUDA"
            report.user_properties.append(("skip_note", note))
    return report


class _SkipGuard:
    """Collects the disallowed skips, lists them in the summary and fails the session."""

    def __init__(self):
        self.skips: list[tuple[str, str]] = []

    def _record(self, report) -> None:
        if not report.skipped or hasattr(report, "wasxfail"):
            return
        props = [tuple(p) for p in getattr(report, "user_properties", ())]  # lists after xdist
        if _ALLOWED in props:
            return
        longrepr = report.longrepr
        if isinstance(longrepr, tuple) and len(longrepr) == 3:
            reason = str(longrepr[2]).removeprefix("Skipped: ")
        else:
            reason = str(longrepr)
        notes = [v for k, v in props if k == "skip_note"]
        self.skips.append((report.nodeid, "; ".join([reason, *notes])))

    def pytest_runtest_logreport(self, report):
        self._record(report)

    def pytest_collectreport(self, report):
        self._record(report)

    def pytest_sessionfinish(self, session, exitstatus):
        if self.skips and exitstatus in (pytest.ExitCode.OK, pytest.ExitCode.NO_TESTS_COLLECTED):
            session.exitstatus = pytest.ExitCode.TESTS_FAILED

    def pytest_terminal_summary(self, terminalreporter):
        if not self.skips:
            return
        tr = terminalreporter
        tr.section("disallowed skips", sep="=", red=True, bold=True)
        for nodeid, reason in self.skips:
            tr.line(f"SKIPPED (not allowed) {nodeid}: {reason}")
        tr.line(
            f"{len(self.skips)} disallowed skip(s): the session fails. Only a test marked cuda may skip on "
            "a machine without CUDA, and one marked no_cuda on a machine with it (tests/conftest.py).",
            red=True,
            bold=True,
        )


def pytest_configure(config):
    config.pluginmanager.register(_SkipGuard(), "warpbump-skip-guard")
