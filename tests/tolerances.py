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
#: Tacview ACMI text keeps three decimals of seconds and degrees.
ACMI_DECIMALS = 1e-3
#: What the ACMI writer's stated rounding allows: 7 decimals of a degree (<= 0.6 cm), 2 of a metre
#: and of a degree [m], [deg].
ACMI_POSITION_ATOL_M, ACMI_ANGLE_ATOL_DEG = 0.012, 0.0051
#: How closely the fit's simulated outputs reproduce the measurement model on noise-free records
#: from the same aircraft (float64 rounding through 8 s of flight), per unit of the channel's scale.
FIT_PREDICTION_ATOL = 1e-7
#: Downwash lag (tests/test_downwash.py). The linearised Cm_alpha_dot against the textbook's
#: -2 a_t V_H (d eps / d alpha) l_t / c (Etkin & Reid sec. 5.8, Nelson sec. 3.5), which leaves out
#: the tail's drag, its height above the CG and the tilt of its lift by eps: a few tenths of a percent
#: at the seed's geometry; bounded at 2 %.
CM_ALPHA_DOT_RTOL = 0.02
#: The short-period root with the full lag against the quasi-steady downwash plus the textbook
#: Cm_alpha_dot (its first-order term): the lag's higher terms, |lambda_sp l_t / V|^2 ~ 0.05 at the
#: seed's geometry (measured 5.5 % on the real part, 0.2 % on the frequency); bounded at 10 %.
SHORT_PERIOD_DAMPING_RTOL = 0.10
#: RK4 against the analytic exponential of the lag under held alpha, dt << l_t / V (float64).
LAG_EXPONENTIAL_RTOL = 1e-8
#: Explicit Euler against RK4 over 0.5 s at dt = 1 ms: Euler's O(dt) global error on a rollout [rad].
EULER_RK4_LAG_ATOL = 1e-4

#: The PA-28 file (benchmarks/pa28_model.py) against pa28.xml's mass_balance: its 6 significant digits.
PA28_FILE_RTOL = 1e-5
#: Its product of inertia I_xz per I_zz: JSBSim's pa28 has none; the element model's tail structure, placed
#: where the tail is (fin 42 in up, 170 in aft), gives 16.9 slug ft^2 (0.7 % of I_zz), which an element's
#: diagonal local inertia cannot cancel.
PA28_PRODUCT_OF_INERTIA_REL = 0.01
#: The PA-28's level trim against JSBSim's pa28 (no fitted parameter; the benchmark's criterion is 1 deg):
#: a guard against gross errors, measured 1.7-2.0 deg at 45-50 m/s, 1000 m (docs/pa28.md) [deg].
PA28_JSBSIM_TRIM_ALPHA_DEG = 2.5
#: Its trimmed thrust (= drag in level flight) against JSBSim's: public-data parasite drag against the
#: reference's CD0 + CDgear (0.049 on 160 ft^2): measured 31 % low at 46 m/s, 24 % at 52 m/s, 1000 m.
PA28_JSBSIM_TRIM_THRUST_RTOL = 0.35
#: Its trimmed throttle against JSBSim's (both on propC8v's 27 deg tables; the engine here has a constant
#: full-throttle torque, JSBSim's its manifold-pressure model): measured 0.10 low at 46 m/s, 0.055 at 50 m/s.
PA28_JSBSIM_TRIM_THROTTLE = 0.15

__all__ = ["ACMI_ANGLE_ATOL_DEG", "ACMI_DECIMALS", "ACMI_POSITION_ATOL_M", "CODEGEN_LOADS_RTOL",
__all__ = ["ACMI_ANGLE_ATOL_DEG", "ACMI_DECIMALS", "ACMI_POSITION_ATOL_M", "CM_ALPHA_DOT_RTOL", "CODEGEN_LOADS_RTOL",
           "EULER_RK4_LAG_ATOL", "LAG_EXPONENTIAL_RTOL", "SHORT_PERIOD_DAMPING_RTOL",
           "CODEGEN_ROLLOUT_RTOL",
           "F32_IDENTITY", "F32_SHORT_CHAIN", "F64_IDENTITY", "F64_JACOBIAN_MODES", "F64_REORDERED", "F64_SHORT_CHAIN",
           "FINITE_DIFFERENCE_ATOL", "FINITE_DIFFERENCE_RTOL", "FIT_PREDICTION_ATOL", "PA28_FILE_RTOL",
           "PA28_JSBSIM_TRIM_ALPHA_DEG", "PA28_JSBSIM_TRIM_THROTTLE", "PA28_JSBSIM_TRIM_THRUST_RTOL",
           "PA28_PRODUCT_OF_INERTIA_REL", "RTOL", "ROUNDOFF",
           "SIX_DIGITS_ATOL", "tol"]

# --- sampled-data tolerances (control.hold, the Dryden coefficient hold) ---------------------

#: A zero-order hold delays a controller's outputs by at most one control period T (T / 2 on
#: average): a held closed loop stays within about T x the largest rate of change of the
#: every-step flight. The bound, in periods (measured: 0.26-0.59 of it at 50, 20 and 10 Hz).
ZOH_DELAY_STEPS = 1.0

__all__ += ["ZOH_DELAY_STEPS"]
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
