"""Shared fixtures of the markerfill Python package tests.

ctest runs them with PYTHONPATH=<build>/python and MARKERFILL_CLI=<the markerfill binary>
(tests/python/CMakeLists.txt); by hand:

    PYTHONPATH=build/python MARKERFILL_CLI=build/clients/markerfill python3 -m pytest tests/python
"""

import os
import pathlib
import subprocess

import pytest

DATA_DIR = pathlib.Path(os.environ.get("MARKERFILL_TEST_DATA_DIR",
                                       pathlib.Path(__file__).resolve().parents[1] / "data"))


@pytest.fixture(scope="session")
def data_dir():
    return DATA_DIR


@pytest.fixture(scope="session")
def cli():
    """Runs the real `markerfill` binary; returns the CompletedProcess (never raises)."""
    path = os.environ.get("MARKERFILL_CLI")
    if not path:
        pytest.fail("MARKERFILL_CLI is not set (the markerfill binary to compare with)")

    def run(*args):
        return subprocess.run([path, *map(str, args)], capture_output=True, text=True,
                              timeout=300)

    return run


def pytest_sessionfinish(session, exitstatus):
    """Fails a run that passed fewer tests than MARKERFILL_PYTEST_MIN_PASSED (set by ctest), so
    a suite that silently skips or stops collecting cannot pass."""
    minimum = int(os.environ.get("MARKERFILL_PYTEST_MIN_PASSED", "0"))
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    passed = len(reporter.stats.get("passed", [])) if reporter is not None else 0
    if exitstatus == 0 and passed < minimum:
        print(f"\nFAIL: only {passed} tests passed, expected at least {minimum}")
        session.exitstatus = 1
