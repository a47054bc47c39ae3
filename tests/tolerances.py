"""Named tolerances of the test suite, in one place, per dtype where the dtype sets them.

The habit of MJX (``_src/forward_test.py`` ``_TOLERANCE``) and jax-md (``test_util.py``): a
comparison of floats names why its bound is what it is. Two kinds:

* round-off, keyed by dtype (``ROUNDOFF[dtype][kind]``, or ``tol(kind, dtype)``): two
  computations that are equal in exact arithmetic and differ only by rounding;
* model and data tolerances (module constants): bounds set by a file's precision, a finite
  difference, a solver's threshold or the physics compared, the same whatever the dtype.

Values are those the tests were written with; changing one is a change of a test's bound.
"""

from __future__ import annotations

import numpy as np

#: Round-off, by dtype and by how far apart the two computations are.
ROUNDOFF = {
    "float64": {
        # the same arithmetic batched or ordered differently (vmap against a loop, a second call)
        "reordered": 1e-14,
        # a short chain of operations done two ways (a trajectory subsampled against recorded, vmap of a rollout)
        "short_chain": 1e-13,
        # an identity through dozens of operations (mass properties, Euler round trips, fitted values read back)
        "identity": 1e-12,
        # Jacobians of one function by forward and reverse mode
        "jacobian_modes": 1e-10,
    },
    "float32": {
        # one conversion of a few operations, stored as float32 (export formats, NumPy against JAX)
        "identity": 1e-6,
        # a chain of float32 operations (a rollout of a dispersed fleet against the baked aircraft)
        "short_chain": 1e-5,
    },
}

#: The suite's default relative tolerance against an independent reference, per dtype.
RTOL = {"float32": 2e-5, "float64": 1e-10}
#: XLA's default code generation against the classic emitters: loads, and 100-step rollouts (where
#: rounding differences grow a little), per dtype.
CODEGEN_LOADS_RTOL = {"float32": 2e-5, "float64": 1e-11}
CODEGEN_ROLLOUT_RTOL = {"float32": 2e-4, "float64": 1e-9}


def tol(kind: str, dtype="float64") -> float:
    """``ROUNDOFF[dtype][kind]`` (dtype a name or a NumPy / JAX dtype)."""
    return ROUNDOFF[np.dtype(dtype).name][kind]


F64_REORDERED = ROUNDOFF["float64"]["reordered"]
F64_SHORT_CHAIN = ROUNDOFF["float64"]["short_chain"]
F64_IDENTITY = ROUNDOFF["float64"]["identity"]
F64_JACOBIAN_MODES = ROUNDOFF["float64"]["jacobian_modes"]
F32_IDENTITY = ROUNDOFF["float32"]["identity"]
F32_SHORT_CHAIN = ROUNDOFF["float32"]["short_chain"]

# --- model and data tolerances -----------------------------------------------------------------

#: Central-difference Jacobians (step ~1e-6 relative) against exact ones.
FINITE_DIFFERENCE_RTOL, FINITE_DIFFERENCE_ATOL = 1e-5, 1e-6
#: Numbers typed in a data file with 6 significant digits (the C172 file's CG) [m].
SIX_DIGITS_ATOL = 1e-3
#: Numbers typed in a data file with 6 significant digits, relative.
SIX_DIGITS_RTOL = 1e-5
#: Tacview ACMI text keeps three decimals of seconds and degrees.
ACMI_DECIMALS = 1e-3
#: What the ACMI writer's stated rounding allows: 7 decimals of a degree (<= 0.6 cm), 2 of a metre
#: and of a degree [m], [deg].
ACMI_POSITION_ATOL_M, ACMI_ANGLE_ATOL_DEG = 0.012, 0.0051
#: How closely the fit's simulated outputs reproduce the measurement model on noise-free records
#: from the same aircraft (float64 rounding through 8 s of flight), per unit of the channel's scale.
FIT_PREDICTION_ATOL = 1e-7

#: The C172 against JSBSim's c172p (tests/test_c172.py; the issue-22 criteria of
#: benchmarks/jsbsim_validation.py): level-trim angle of attack [deg], throttle [0-1] and elevator
#: [jaxflight units, 1 = full deflection: 23 deg down / 28 deg up], and the relative error of a mode's
#: natural frequency. Model tolerances: two different models of one aircraft.
C172_TRIM_ALPHA_DEG = 1.0
C172_TRIM_THROTTLE = 0.05
C172_TRIM_ELEVATOR = 0.1
C172_MODE_FREQUENCY_RTOL = 0.2
#: The C172 file's mass properties against c172p's as JSBSim loads it: 17 elements' numbers kept
#: to 6 significant digits, summed (parallel axes) [relative].
C172_INERTIA_RTOL = 1e-4

__all__ = ["C172_INERTIA_RTOL", "C172_MODE_FREQUENCY_RTOL", "C172_TRIM_ALPHA_DEG", "C172_TRIM_ELEVATOR",
           "C172_TRIM_THROTTLE", "ACMI_ANGLE_ATOL_DEG", "ACMI_DECIMALS", "ACMI_POSITION_ATOL_M", "CODEGEN_LOADS_RTOL",
           "CODEGEN_ROLLOUT_RTOL",
           "F32_IDENTITY", "F32_SHORT_CHAIN", "F64_IDENTITY", "F64_JACOBIAN_MODES", "F64_REORDERED", "F64_SHORT_CHAIN",
           "FINITE_DIFFERENCE_ATOL", "FINITE_DIFFERENCE_RTOL", "FIT_PREDICTION_ATOL", "RTOL", "ROUNDOFF",
           "SIX_DIGITS_ATOL", "SIX_DIGITS_RTOL", "tol"]

# --- lifting-line factors per loading (tests/test_lifting_line.py) ------------------------------

#: Roll damping C_lp of a strip wing against lifting-line theory or a vortex lattice (issue 22: 15 %).
ROLL_DAMPING_RTOL = 0.15
#: A wing's strips against the integrals over its span (trapezoid rule, 20001 points per strip;
#: the elliptic chord's square-root tip makes the largest error).
STRIP_QUADRATURE_RTOL = 1e-5
#: The element rule's derivative against JAX's derivative of the plain formulas, float64
#: (tests/test_gradients.py's RULE_TOL).
ELEMENT_RULE_RTOL, ELEMENT_RULE_ATOL = 1e-9, 1e-8

__all__ += ["ELEMENT_RULE_ATOL", "ELEMENT_RULE_RTOL", "ROLL_DAMPING_RTOL", "STRIP_QUADRATURE_RTOL"]
