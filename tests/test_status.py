"""The status vocabulary (jaxflight.core.status): one enumeration per family, and its users."""

import itertools
import pickle

import jax.numpy as jnp
import numpy as np
import pytest

import jaxflight as jf
from jaxflight.core import status, stepping


@pytest.mark.parametrize("family", status.FAMILIES, ids=lambda f: f.title)
def test_every_code_has_a_unique_value_a_unique_name_and_a_message(family):
    values = [c.value for c in family]
    assert len(set(values)) == len(values)
    assert len({c.name for c in family}) == len(family)
    assert all(isinstance(c.message, str) and c.message for c in family)
    assert list(values) == sorted(values)
    if family.bits:
        assert all(v > 0 and v & (v - 1) == 0 for v in values), "a bit family holds single bits"
    for c in family:
        assert getattr(family, c.name) == c
    assert pickle.loads(pickle.dumps(family)) == family


def test_a_family_rejects_duplicates_and_non_bits():
    with pytest.raises(ValueError, match="unique"):
        status.Family("t", (status.Code(1, "a", "x"), status.Code(1, "b", "y")), bits=False)
    with pytest.raises(ValueError, match="one bit"):
        status.Family("t", (status.Code(3, "a", "x"),), bits=True)
    with pytest.raises(ValueError, match="message"):
        status.Family("t", (status.Code(1, "a", ""),), bits=True)
    with pytest.raises(AttributeError, match="no code"):
        _ = status.EVENTS.not_an_event


def test_describe_names_the_bits_or_the_code():
    assert status.LANE_STATUS.describe(0) == "ok"
    assert status.LANE_STATUS.describe(1 | 4) == "nonfinite, nonfinite_input"
    assert status.LANE_STATUS.describe(8) == "unknown(8)"
    assert status.TRIM_LIMITS.describe(0) == "not trimmed"
    assert status.TRIM_STATUS.describe(2) == "max_iterations"
    assert status.TRIM_STATUS.describe(9) == "unknown(9)"
    text = status.describe_trim(np.array([1, 0]), np.array([1 | 16, 0]))
    assert list(text) == ["infeasible: stall, elevator_full_up", "converged"]


def test_the_public_names_are_aliases_of_the_families():
    assert (jf.STATUS_NONFINITE, jf.STATUS_INVALID_DT, jf.STATUS_NONFINITE_INPUT) == (
        status.LANE_STATUS.nonfinite.value, status.LANE_STATUS.invalid_dt.value,
        status.LANE_STATUS.nonfinite_input.value)
    assert jf.STATUS_NAMES == status.LANE_STATUS.names()
    assert jf.TRIM_STATUS_NAMES == status.TRIM_STATUS.names()
    assert jf.LIMIT_NAMES == status.TRIM_LIMITS.names()
    assert jf.montecarlo.EVENT_BITS == {c.name: c.value for c in status.EVENTS}
    from jaxflight.export.recording import OUTCOMES

    assert OUTCOMES == tuple(c.name for c in sorted(status.OUTCOMES, reverse=True))
    assert OUTCOMES[-1] == "nominal" and OUTCOMES[0] == "nonfinite"


def test_the_families_keep_the_values_written_in_result_files():
    # results.npz / summary.json / trim.csv hold these numbers: a renumbering breaks old files.
    assert {c.name: c.value for c in status.LANE_STATUS} == {"nonfinite": 1, "invalid_dt": 2, "nonfinite_input": 4}
    assert {c.name: c.value for c in status.EVENTS} == {"ground": 1, "stall": 2, "load_factor": 4, "nonfinite": 8}
    assert {c.name: c.value for c in status.TRIM_STATUS} == {"converged": 0, "infeasible": 1, "max_iterations": 2,
                                                            "nonfinite": 3}


def test_the_lane_bits_cover_what_the_guard_can_set():
    """Every combination of bad dt, bad input and a step turning non-finite sets only known bits,
    and every bit of ``LANE_STATUS`` is reachable."""
    known = sum(status.LANE_STATUS.values)
    seen = 0
    finite, bad = jnp.array([1.0, 2.0]), jnp.array([1.0, jnp.nan])
    for dt, old, new, inputs_ok, prior in itertools.product((0.01, 0.0, jnp.nan), (finite, bad), (finite, bad),
                                                            (True, False), (0, 1)):
        _, bits = stepping.guard(old, jnp.int32(prior), new, jnp.asarray(dt), jnp.asarray(inputs_ok))
        bits = int(bits)
        assert bits & ~known == 0, f"the guard set unknown bits {bits & ~known}"
        seen |= bits
    assert seen == known, f"bits never set by the guard: {status.LANE_STATUS.describe(known & ~seen)}"


def test_a_nonfinite_lane_reads_nonfinite_in_every_family_fed_by_the_lane_status():
    """One meaning of "nonfinite": a lane whose step turned NaN is flagged by the guard, and the
    families derived from the lane status call it "nonfinite" too."""
    _, bits = stepping.guard(jnp.array([1.0]), jnp.int32(0), jnp.array([jnp.nan]), jnp.asarray(0.01))
    assert status.LANE_STATUS.describe(bits) == "nonfinite"
    for family in (status.EVENTS, status.OUTCOMES, status.TERMINATIONS, status.TRIM_STATUS):
        assert "nonfinite" in family.messages()
