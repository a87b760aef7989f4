"""Branch-free float32 sine, cosine and atan2 for the lane kernels (numba, a few float32 ulp).

The lane kernels (``flocking_core.trial.lanes``) run one robot of many trials side by side in a
loop over lanes, which LLVM turns into SIMD instructions only if the loop calls no library
function and takes no branch; in float32, sixteen lanes fit one AVX-512 register. These are
polynomial versions of ``math.sin``/``math.cos`` (the Cephes ``sinf``/``cosf`` kernels after a
three-part Cody-Waite reduction by pi/2) and ``math.atan2`` (Cephes ``atanf``), written with
arithmetic selects: within a few float32 ulp of the exact values (at most 1e-6 absolute over
[-10, 10]: tests/test_lane_engine.py), so trials run through them diverge from the exact engine's
as chaotic trajectories do, and agree only in distribution. Every operation is a correctly rounded
IEEE one (no fast-math flags), so a lane's result is the same in the vector loop and in its scalar remainder: a trial's
result does not depend on its lane. Every constant is a float32, so no operation is promoted to
float64.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

FLOAT = np.float32  # the lane kernels' float type
ZERO = np.float32(0.0)
ONE = np.float32(1.0)
HALF = np.float32(0.5)
TWO = np.float32(2.0)
INF = np.float32(np.inf)
PI = np.float32(math.pi)
TWO_PI = np.float32(2.0 * math.pi)
TINY = np.float32(1e-12)  # below this a length (m) or direction component counts as zero
_PIO2 = np.float32(0.5 * math.pi)
_PIO4 = np.float32(0.25 * math.pi)
_TWO_OVER_PI = np.float32(2.0 / math.pi)
_QUARTER = np.float32(0.25)
_FOUR = np.float32(4.0)
_PIO2_1 = np.float32(1.5703125)  # pi/2 in three parts (Cephes sinf)
_PIO2_2 = np.float32(4.837512969970703125e-4)
_PIO2_3 = np.float32(7.54978995489188216e-8)
_S1, _S2, _S3 = np.float32(-1.9515295891e-4), np.float32(8.3321608736e-3), np.float32(-1.6666654611e-1)
_C1, _C2, _C3 = np.float32(2.443315711809948e-5), np.float32(-1.388731625493765e-3), np.float32(4.166664568298827e-2)
_A1, _A2, _A3 = np.float32(8.05374449538e-2), np.float32(-1.38776856032e-1), np.float32(1.99777106478e-1)
_A4 = np.float32(-3.33329491539e-1)
_TAN_PI8 = np.float32(0.4142135623730950)


@njit(cache=True, error_model="numpy", inline="always")
def select(cond: bool, a: float, b: float) -> float:
    """Return ``a`` if ``cond`` else ``b`` (a compare and select; no branch once inlined)."""
    return a if cond else b


@njit(cache=True, error_model="numpy", inline="always")
def sincos(x: float) -> tuple[float, float]:
    """Return (sin x, cos x) of a float32 x (|x| up to ~1e3 rad), within a few float32 ulp."""
    k = np.floor(x * _TWO_OVER_PI + HALF)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    s = ((_S1 * z + _S2) * z + _S3) * z * r + r
    c = ((_C1 * z + _C2) * z + _C3) * z * z - HALF * z + ONE
    q = k - _FOUR * np.floor(k * _QUARTER)  # quadrant 0..3
    odd = (q == ONE) | (q == np.float32(3.0))
    sin_x = select(odd, c, s)
    cos_x = select(odd, s, c)
    sin_x = select(q >= TWO, -sin_x, sin_x)
    cos_x = select((q == ONE) | (q == TWO), -cos_x, cos_x)
    return sin_x, cos_x


@njit(cache=True, error_model="numpy", inline="always")
def _atan_unit(t: float) -> float:
    """Return atan t for a float32 t in [0, 1] (Cephes atanf: a polynomial on [0, tan pi/8], else via (t-1)/(t+1))."""
    far = t > _TAN_PI8
    u = select(far, (t - ONE) / (t + ONE), t)
    z = u * u
    v = (((_A1 * z + _A2) * z + _A3) * z + _A4) * z * u + u
    return select(far, _PIO4 + v, v)


@njit(cache=True, error_model="numpy", inline="always")
def vector_angle(x: float, y: float) -> float:
    """Direction (rad, (-pi, pi]) of the float32 vector (x, y), 0 for the zero vector: ``law.vector_angle``."""
    ax = abs(x)
    ay = abs(y)
    big = select(ax > ay, ax, ay)
    small = select(ax > ay, ay, ax)
    ratio = select(big > ZERO, small / select(big > ZERO, big, ONE), ZERO)
    a = _atan_unit(ratio)
    a = select(ay > ax, _PIO2 - a, a)
    a = select(x < ZERO, PI - a, a)
    return select(y < ZERO, -a, a)


@njit(cache=True, error_model="numpy", inline="always")
def wrap(angle: float) -> float:
    """Wrap a float32 angle (rad) to (-pi, pi], as ``law.wrap_angle``."""
    wrapped = angle - TWO_PI * np.floor((angle + PI) / TWO_PI)
    return select(wrapped <= -PI, PI, wrapped)
