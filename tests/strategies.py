"""Hypothesis strategies for the fuzz suite (tests/test_fuzz.py, tests/test_fuzz_smooth.py).

Quaternions at scales 1e-300 .. 1e300, exact identities, antipodes and near-π rotations; trajectories with bursts,
still cameras, gross and near-180° outliers and covariances 1e-300 .. 1e300; trajectory files with truncation,
long numbers and wrong JSON types.

``fuzz_settings(n)`` runs ``n`` examples under ``make test`` and ``100 n`` under the ``fuzz`` hypothesis profile
(``POSEKIT_FUZZ=1``, which ``make fuzz`` sets; registered in tests/conftest.py).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from posekit import quat as Q
from posekit.pose import Pose
from posekit.trajectory import Trajectory

FUZZ_FACTOR = 100  # examples under the fuzz profile, per example of `make test`


def fuzz_settings(n: int) -> settings:
    """``n`` examples (``100 n`` under the ``fuzz`` profile); no deadline (numba compiles on first use)."""
    factor = FUZZ_FACTOR if settings.get_current_profile_name() == "fuzz" else 1
    return settings(
        max_examples=n * factor, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
    )


# ---------------------------------------------------------------------------------------------- numbers
finite = st.floats(allow_nan=False, allow_infinity=False)  # everything from -1.8e308 to 1.8e308, denormals too
exponents = st.floats(-300, 300)
scales = exponents.map(lambda e: 10.0**e)
angles = st.floats(-10.0, 10.0)


def hypot(v: Any) -> float:
    """|v| by Python's math.hypot (overflow- and underflow-safe since 3.8): the reference norm of the fuzz suite."""
    return math.hypot(*[float(x) for x in v])


# ---------------------------------------------------------------------------------------------- quaternions
@st.composite
def unit_quats(draw: Any) -> np.ndarray:
    """A unit quaternion: uniform, an exact identity (either sign), a coordinate axis (π rotations), near π
    (w of 1e-300 .. 1e-3), or near the identity (vector of 1e-300 .. 1e-3)."""
    kind = draw(st.sampled_from(["random", "identity", "axis", "near_pi", "near_identity"]))
    sign = draw(st.sampled_from([1.0, -1.0]))
    if kind == "identity":
        return np.array([sign, 0.0, 0.0, 0.0])
    if kind == "axis":
        q = np.zeros(4)
        q[draw(st.integers(1, 3))] = sign
        return q
    u = draw(st.lists(st.floats(-1, 1), min_size=3, max_size=3))
    d = np.array(u) if hypot(u) > 1e-3 else np.array([1.0, 0.0, 0.0])
    d = d / hypot(d)
    if kind == "random":
        seed = draw(st.integers(0, 2**32 - 1))
        return Q.random((), seed)
    small = 10.0 ** draw(st.floats(-300, -3))
    if kind == "near_pi":  # cos(θ/2) = small: θ = π - 2 small
        return sign * np.array([small, *(d * math.sqrt(1 - small * small))])
    return sign * np.array([math.sqrt(1 - small * small), *(d * small)])


@st.composite
def scaled_quats(draw: Any) -> np.ndarray:
    """A unit quaternion times a scale of 1e-300 .. 1e300, or four arbitrary finite floats."""
    if draw(st.integers(0, 4)) == 0:
        return np.array(draw(st.lists(finite, min_size=4, max_size=4)))
    return draw(unit_quats()) * draw(scales)


@st.composite
def quat_pairs(draw: Any) -> tuple[np.ndarray, np.ndarray]:
    """Two quaternions, each at its own scale: independent, antipodal (b = -c a), equal, or about π apart."""
    a = draw(unit_quats())
    kind = draw(st.sampled_from(["independent", "antipodal", "equal", "half_turn"]))
    if kind == "independent":
        b = draw(unit_quats())
    elif kind == "antipodal":
        b = -a
    elif kind == "equal":
        b = a.copy()
    else:  # a rotated by π - 2·small about a random axis
        b = Q.multiply(a, draw(unit_quats().filter(lambda q: abs(q[0]) < 1e-3)))
    return a * draw(scales), b * draw(scales)


def in_range(q: Any, lo: float = 1e-149, hi: float = 1e149) -> bool | None:
    """True when |q| is safely inside the range posekit normalises (|q|² in (1e-300, 1e300)), False when it is
    safely outside, None at the edge (either answer is right)."""
    n = hypot(q)
    if lo < n < hi:
        return True
    if n < lo / 10 or n > hi * 10:
        return False
    return None


# ---------------------------------------------------------------------------------------------- trajectories
@st.composite
def timestamps(draw: Any, min_n: int = 2, max_n: int = 40) -> np.ndarray:
    """Strictly increasing times: regular, in bursts (frames 1e-6 .. 1e-2 s apart, bursts up to 1e4 s apart),
    or at a large offset (Unix-epoch seconds)."""
    n = draw(st.integers(min_n, max_n))
    kind = draw(st.sampled_from(["regular", "bursts", "epoch", "jittered"]))
    t0 = draw(st.floats(-1e3, 1e3)) if kind != "epoch" else 1.7e9 + draw(st.floats(0, 1e6))
    if kind == "bursts":
        step = 10.0 ** draw(st.floats(-6, -2))
        gap = 10.0 ** draw(st.floats(0, 4))
        burst = draw(st.integers(1, 8))
        dt = np.where(np.arange(n - 1) % burst == burst - 1, gap, step)
    elif kind == "jittered":
        dt = np.array(draw(st.lists(st.floats(1e-3, 1.0), min_size=n - 1, max_size=n - 1)))
    else:
        dt = np.full(n - 1, 1 / 30 if kind == "regular" else 0.05)
    t = t0 + np.concatenate([[0.0], np.cumsum(dt)])
    keep = np.concatenate([[True], np.diff(t) > 0])  # an offset of 1.7e9 can swallow a 1e-6 step
    return t[keep]


@st.composite
def trajectories(draw: Any, min_n: int = 2, max_n: int = 40, covariance: bool | None = None) -> Trajectory:
    """A camera path: turning at up to 2 rad/s with noise, or still (identity rotations, constant or noisy
    centres); with gross outliers (uniform random rotations) and near-180° outliers at random frames; optionally
    a covariance of 1e-300 .. 1e300 times a random SPD matrix."""
    t = draw(timestamps(min_n, max_n))
    n = t.shape[0]
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    if draw(st.booleans()):  # still camera
        q = np.tile(draw(unit_quats()), (n, 1))
        c = np.zeros((n, 3)) + (rng.normal(size=(n, 3)) * 10.0 ** draw(st.floats(-9, 0)) if draw(st.booleans()) else 0)
    else:
        rate = rng.normal(size=3) * draw(st.floats(0, 2))
        noise = draw(st.floats(0, 0.05))
        rv = (t - t[0])[:, None] * rate + rng.normal(size=(n, 3)) * noise
        q = Q.multiply(Q.from_rotvec(rv), Q.random((), rng))
        c = np.cumsum(rng.normal(size=(n, 3)), axis=0) * draw(st.floats(0, 1))
    n_out = draw(st.integers(0, max(0, n // 5)))
    for i in rng.choice(n, size=n_out, replace=False) if n_out else []:
        if draw(st.booleans()):
            q[i] = Q.random((), rng)  # gross outlier
        else:
            axis = rng.normal(size=3)
            q[i] = Q.multiply(q[i], Q.from_axis_angle(axis, np.pi - 10.0 ** draw(st.floats(-12, -1))))
        c[i] += rng.normal(size=3) * draw(st.sampled_from([0.0, 1.0, 100.0]))
    cov = None
    if covariance or (covariance is None and draw(st.booleans())):
        a = rng.normal(size=(n, 6, 6))
        spd = np.einsum("nij,nkj->nik", a, a) + 6 * np.eye(6)
        cov = spd * 10.0 ** draw(st.floats(-300, 300))
        cov = np.where(np.isfinite(cov), cov, 0.0)
    return Trajectory(t, Pose(q, c), covariance=cov)


# ---------------------------------------------------------------------------------------------- files
LONG_NUMBERS = [
    "1" * 400,
    "0." + "0" * 400 + "1",
    "1e999",
    "-1e999",
    "1e-999",
    "12345678901234567890123",
    "9" * 30 + ".5",
    "nan",
    "inf",
    "0x10",
    "1_000",
    "١٢٣",  # Arabic-Indic digits: float() takes them
    "",
]


@st.composite
def mangled_text(draw: Any, text: str) -> str:
    """``text`` truncated at a random character, with one field replaced by a long or odd number, a line
    duplicated or dropped, or left as it is."""
    kind = draw(st.sampled_from(["truncate", "number", "duplicate", "drop", "asis"]))
    lines = text.splitlines(keepends=True)
    if kind == "truncate":
        return text[: draw(st.integers(0, len(text)))]
    if kind in ("duplicate", "drop") and lines:
        i = draw(st.integers(0, len(lines) - 1))
        return "".join(lines[: i + 1] + lines[i:] if kind == "duplicate" else lines[:i] + lines[i + 1 :])
    if kind == "number" and lines:
        i = draw(st.integers(0, len(lines) - 1))
        sep = "," if "," in lines[i] else " "
        fields = lines[i].rstrip("\n").split(sep)
        j = draw(st.integers(0, len(fields) - 1))
        fields[j] = draw(st.sampled_from(LONG_NUMBERS))
        lines[i] = sep.join(fields) + "\n"
        return "".join(lines)
    return text


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | finite | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
    max_leaves=6,
)
