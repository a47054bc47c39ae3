"""Shared fixtures: float64 contexts and the seed's aircraft; the suite's XLA flags."""

# Compile with XLA:CPU's classic loop emitters: the suite is dominated by compiling gradient
# graphs, which this makes 2-3x faster (two gradient tests of test_api: 113 s -> 51 s CPU time).
# What users run (XLA's defaults) is checked against this in test_default_codegen.py, in a
# subprocess with the flag removed. jaxlib 0.11 removed the flag: there the suite compiles
# with XLA's defaults. Set before any computation (XLA reads XLA_FLAGS when a backend starts).
import os

from jaxflight.core.compilation import CLASSIC_EMITTERS_FLAG, configure_xla

# The tests (and the commands they start) do not write the user's compilation cache, which the
# jaxflight command keeps by default (jaxflight.cli.configure_compile_cache); test_cli checks it.
os.environ.setdefault("JAXFLIGHT_COMPILE_CACHE", "0")

CLASSIC_EMITTERS = CLASSIC_EMITTERS_FLAG.lstrip("-") in configure_xla(vector_width=None, classic_emitters=True)

import jax  # noqa: E402
import pytest  # noqa: E402

import jaxflight as jf  # noqa: E402

# Named tolerances: tests/tolerances.py.


@pytest.fixture
def x64():
    """Run the test body with float64 enabled (and restore afterwards)."""
    with jax.enable_x64(True):
        yield


@pytest.fixture
def bourg64(x64):
    """The seed's aircraft with float64 leaves."""
    return jf.bourg()
