"""Fixtures shared by the test modules."""

import os

import pytest

from gyrostab.crosssim import SimulatorMissing, require
from gyrostab.verilated import CACHE_VARIABLE as VERILATOR_CACHE
from gyrostab.verilog import CACHE_VARIABLE as VERILOG_CACHE


def _simulator(name):
    try:
        require(name)
    except SimulatorMissing as error:
        pytest.fail(f"cannot run: {error}", pytrace=False)


def shared_directory(tmp_path_factory, name):
    """A directory of this test run that every pytest-xdist worker shares."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent                  # the run's directory, above the workers' own
    path = base / name
    path.mkdir(exist_ok=True)
    return path


@pytest.fixture(scope="session", autouse=True)
def build_caches(tmp_path_factory):
    """Verilator builds and Verilog conversions are shared by the whole run: a design (the
    hash of its Verilog) is built once, whichever worker needs it first (gyrostab.verilated
    locks the cache), and an RTLIL text is converted once (by both workers if they meet it at
    the same time: the conversion is not locked, its file is written whole)."""
    caches = {VERILATOR_CACHE: "verilator", VERILOG_CACHE: "verilog"}
    previous = {variable: os.environ.get(variable) for variable in caches}
    for variable, name in caches.items():
        os.environ[variable] = str(shared_directory(tmp_path_factory, name))
    yield
    for variable, value in previous.items():
        if value is None:
            del os.environ[variable]
        else:
            os.environ[variable] = value


@pytest.fixture
def icarus():
    """Icarus Verilog must be installed: a missing simulator fails the test, it is not
    skipped (the Verilog tests are part of every CI run)."""
    _simulator("icarus")


@pytest.fixture
def verilator():
    """Verilator (with make and g++) must be installed, as :func:`icarus`."""
    _simulator("verilator")
