"""Branch-free sine, cosine and atan2 for the lane kernels (numba, float64, a few ulp).

The lane kernels (``flocking_core.trial.lanes``) run one robot of many trials side by side in a
loop over lanes, which LLVM turns into SIMD instructions only if the loop calls no library
function and takes no branch. These are polynomial versions of ``math.sin``/``math.cos`` (the
fdlibm kernels after a three-part Cody-Waite reduction by pi/2) and ``math.atan2`` (the Cephes
rational approximation), written with arithmetic selects: a few ulp from the library's results
(measured: at most 2e-16 absolute over [-10, 10]), not bit-identical, so trials run through them
diverge from the exact engine's as chaotic trajectories do, and agree only in distribution.
Every operation is a correctly rounded IEEE one (no fast-math flags), so a lane's result is the
same in the vector loop and in its scalar remainder: a trial's result does not depend on its lane.
"""
from __future__ import annotations

import math

from numba import njit

_TWO_OVER_PI = 0.6366197723675814
_PIO2_1 = 1.57079632673412561417e00  # pi/2 in three parts (fdlibm)
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624879595063154e-21
_MOREBITS = 6.123233995736765886130e-17  # pi/2 - float(pi/2)


@njit(cache=True, error_model="numpy", inline="always")
def select(cond: bool, a: float, b: float) -> float:
    """Return ``a`` if ``cond`` else ``b`` (a compare and select; no branch once inlined)."""
    return a if cond else b


@njit(cache=True, error_model="numpy", inline="always")
def sincos(x: float) -> tuple[float, float]:
    """Return (sin x, cos x) for |x| up to ~1e5 rad, within a few ulp of ``math.sin``/``math.cos``."""
    k = math.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    s = r + r * z * (-1.66666666666666324348e-01 + z * (8.33333333332248946124e-03 + z * (
        -1.98412698298579493134e-04 + z * (2.75573137070700676789e-06 + z * (
            -2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)))))
    poly = z * (4.16666666666666019037e-02 + z * (-1.38888888888741095749e-03 + z * (
        2.48015872894767294178e-05 + z * (-2.75573143513906633035e-07 + z * (
            2.08757232129817482790e-09 + z * -1.13596475577881948265e-11)))))
    half = 0.5 * z
    w = 1.0 - half
    c = w + (((1.0 - w) - half) + z * poly)
    q = k - 4.0 * math.floor(k * 0.25)  # quadrant 0..3
    odd = (q == 1.0) | (q == 3.0)
    sin_x = select(odd, c, s)
    cos_x = select(odd, s, c)
    sin_x = select(q >= 2.0, -sin_x, sin_x)
    cos_x = select((q == 1.0) | (q == 2.0), -cos_x, cos_x)
    return sin_x, cos_x


@njit(cache=True, error_model="numpy", inline="always")
def _atan_unit(t: float) -> float:
    """Return atan t for t in [0, 1] (Cephes atan: a rational function on [0, 0.66], else by atan((t-1)/(t+1)))."""
    far = t > 0.66
    u = select(far, (t - 1.0) / (t + 1.0), t)
    z = u * u
    p = (((-8.750608600031904122785e-01 * z - 1.615753718733365076637e01) * z - 7.500855792314704667340e01) * z
         - 1.228866684490136173410e02) * z - 6.485021904942025371773e01
    q = ((((z + 2.485846490142306297962e01) * z + 1.650270098316988542046e02) * z + 4.328810604912902668951e02) * z
         + 4.853903996359136964868e02) * z + 1.945506571482613964425e02
    v = u * (z * p / q) + u
    return select(far, 0.25 * math.pi + (v + 0.5 * _MOREBITS), v)


@njit(cache=True, error_model="numpy", inline="always")
def vector_angle(x: float, y: float) -> float:
    """Direction (rad, (-pi, pi]) of the vector (x, y), 0 for the zero vector: ``law.vector_angle`` without atan2."""
    ax = abs(x)
    ay = abs(y)
    big = select(ax > ay, ax, ay)
    small = select(ax > ay, ay, ax)
    ratio = select(big > 0.0, small / select(big > 0.0, big, 1.0), 0.0)
    a = _atan_unit(ratio)
    a = select(ay > ax, (0.5 * math.pi - a) + _MOREBITS, a)
    a = select(x < 0.0, (math.pi - a) + 2.0 * _MOREBITS, a)
    return select(y < 0.0, -a, a)


@njit(cache=True, error_model="numpy", inline="always")
def wrap(angle: float) -> float:
    """Wrap an angle (rad) to (-pi, pi], as ``law.wrap_angle`` (the same operations)."""
    wrapped = angle - 2.0 * math.pi * math.floor((angle + math.pi) / (2.0 * math.pi))
    return select(wrapped <= -math.pi, math.pi, wrapped)
