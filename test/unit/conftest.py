"""Configuration of every unit test: src/ on sys.path; warnings are errors.

Warnings as errors (as hmmlearn's test run does): a deprecation or a numerical
warning fails the test that raised it.  A test that expects a warning says so
with ``pytest.warns``; a third-party warning we cannot fix gets a narrow
``pytest.mark.filterwarnings("ignore:...")`` with the reason, next to the test.
"""
import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SRC = os.path.join(ROOT, "src")
if SRC not in sys.path:
    sys.path.insert(0, SRC)


def pytest_configure(config):
    # as the ini option `filterwarnings = error`, for the tests under test/unit (this conftest is
    # loaded only when they are collected); marks on a test still take precedence
    config.addinivalue_line("filterwarnings", "error")


@pytest.fixture
def fail_after_files(monkeypatch):
    """``fail_after_files(k)``: from then on, the file after the ``k``-th one written through
    ``io.atomic_write_bytes`` raises ``OSError("simulated crash after file k")`` -- a writer killed
    between two files.  Returns the list of paths attempted."""
    import smach_recovery.io as srio
    real = srio.atomic_write_bytes

    def arm(k):
        calls = []

        def failing(path, data):
            calls.append(path)
            if len(calls) > k:
                raise OSError(f"simulated crash after file {k}")
            real(path, data)

        monkeypatch.setattr(srio, "atomic_write_bytes", failing)
        return calls

    return arm
