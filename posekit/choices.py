"""The named choices of posekit's functions and commands, defined once.

Each is a :class:`enum.StrEnum`, so a member *is* its string (``SmoothMethod.SPLINE == "spline"``) and plain
strings keep working everywhere. The API's validators (:func:`choose`), the CLI's ``click.Choice`` lists and the
``--json`` output all take their names from here. This module imports nothing heavy (no numpy).

==========================  ================================================  ==============================
enum                        values                                            used by
==========================  ================================================  ==============================
:class:`SmoothMethod`       spline, window, squad                             ``smooth(method=)``
:class:`SmoothLoss`         tukey, huber, cauchy, l2                          ``smooth(loss=)``
:class:`AverageMethod`      markley, chordal, geodesic, median, robust        ``average_rotations(method=)``
:class:`RobustLoss`         huber, cauchy                                     ``average_rotations(loss=)``
:class:`InterpMethod`       squad, slerp, spline                              ``Trajectory.interpolate``
:class:`AlignMethod`        none, se3, sim3                                   ``average(align=)``
:class:`EvalAlign`          none, se3, sim3, posyaw, scale, origin, so3       ``evaluate(align=)``
:class:`DeltaUnit`          frames, meters, degrees, radians, seconds         ``rpe(delta_unit=)``
:class:`PairsFrom`          estimate, reference                               ``rpe(pairs_from=)``
:class:`EstimateMethod`     charuco, features                                 ``estimate.from_scene(method=)``
:class:`Duplicates`         first, last, mean, error                          every reader (``duplicates=``)
==========================  ================================================  ==============================

Combinations that do not go together are listed in :data:`SMOOTH_LOSSES` (the losses each smoothing method
supports) and refused by :func:`smooth_loss` with an error that names both choices.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Any, TypeVar

from .errors import PosekitError

__all__ = [
    "SmoothMethod",
    "SmoothLoss",
    "AverageMethod",
    "RobustLoss",
    "GraphLoss",
    "InterpMethod",
    "AlignMethod",
    "EvalAlign",
    "DeltaUnit",
    "PairsFrom",
    "EstimateMethod",
    "Duplicates",
    "SMOOTH_LOSSES",
    "DEFAULT_ROBUST_LOSS",
    "choose",
    "names",
    "smooth_loss",
]


class SmoothMethod(StrEnum):
    """Smoothing methods (:func:`posekit.smooth.smooth`)."""

    SPLINE = "spline"  # robust penalised spline on SO(3) x R³, strength by GCV
    WINDOW = "window"  # robust Gaussian-weighted window averages
    SQUAD = "squad"  # robust key frames joined by SQUAD


class SmoothLoss(StrEnum):
    """Robust losses of the smoothers (``l2``: none)."""

    TUKEY = "tukey"
    HUBER = "huber"
    CAUCHY = "cauchy"
    L2 = "l2"


class AverageMethod(StrEnum):
    """Rotation averages (:func:`posekit.average.average_rotations`)."""

    MARKLEY = "markley"
    CHORDAL = "chordal"
    GEODESIC = "geodesic"
    MEDIAN = "median"
    ROBUST = "robust"


class RobustLoss(StrEnum):
    """Losses of ``average_rotations(method="robust")``."""

    HUBER = "huber"
    CAUCHY = "cauchy"


class GraphLoss(StrEnum):
    """Robust losses of :func:`posekit.graph.rotation_graph`'s refinement."""

    GEMAN_MCCLURE = "geman-mcclure"
    CAUCHY = "cauchy"
    HUBER = "huber"


class InterpMethod(StrEnum):
    """Trajectory resampling (:meth:`posekit.Trajectory.interpolate`): rotation curve (position curve)."""

    SQUAD = "squad"  # Squad (cubic Hermite positions), C1
    SLERP = "slerp"  # Slerp (linear positions), C0
    SPLINE = "spline"  # RotationSpline (natural cubic positions), C2


class AlignMethod(StrEnum):
    """Alignment before APE (:func:`posekit.evaluate.evaluate`)."""

    NONE = "none"
    SE3 = "se3"
    SIM3 = "sim3"


class DeltaUnit(StrEnum):
    """What the RPE pair spacing ``delta`` counts."""

    FRAMES = "frames"
    METERS = "meters"
    DEGREES = "degrees"
    RADIANS = "radians"
    SECONDS = "seconds"


class EvalAlign(StrEnum):
    """Alignment of an estimate before its errors (:func:`posekit.evaluate.align`): Umeyama ``se3`` / ``sim3``,
    rpg's 4-DoF ``posyaw`` (yaw about the reference's z, plus translation), ``scale`` only (evo ``-s``), the first
    pose onto the reference's (``origin``, evo ``--align_origin``), rotation only about the origin (``so3``)."""

    NONE = "none"
    SE3 = "se3"
    SIM3 = "sim3"
    POSYAW = "posyaw"
    SCALE = "scale"
    ORIGIN = "origin"
    SO3 = "so3"


class PairsFrom(StrEnum):
    """Which trajectory's frames choose the RPE pairs (evo ``--pairs_from_reference``)."""

    ESTIMATE = "estimate"
    REFERENCE = "reference"


class EstimateMethod(StrEnum):
    """Pose estimators of :func:`posekit.estimate.from_scene`."""

    CHARUCO = "charuco"
    FEATURES = "features"


class Duplicates(StrEnum):
    """What a reader does with repeated timestamps (:func:`posekit.sync.apply_stamp_policy`)."""

    FIRST = "first"  # keep the first of each run of equal stamps (default; a warning says how many were dropped)
    LAST = "last"  # keep the last
    MEAN = "mean"  # average the repeated poses (rotation average, mean position)
    ERROR = "error"  # a repeated stamp is an error naming the line


# The robust loss of average_rotations(method="robust"): a coherent outlier cluster pulls Huber (and the L1
# median) by about the noise, not Cauchy.
DEFAULT_ROBUST_LOSS = RobustLoss.CAUCHY

# The losses each smoothing method supports; the first is its default.
SMOOTH_LOSSES: dict[SmoothMethod, tuple[SmoothLoss, ...]] = {
    SmoothMethod.SPLINE: (SmoothLoss.TUKEY, SmoothLoss.HUBER, SmoothLoss.CAUCHY, SmoothLoss.L2),
    SmoothMethod.WINDOW: (SmoothLoss.CAUCHY, SmoothLoss.HUBER, SmoothLoss.L2),
    SmoothMethod.SQUAD: (SmoothLoss.CAUCHY, SmoothLoss.HUBER, SmoothLoss.L2),
}

E = TypeVar("E", bound=StrEnum)


def names(enum: type[StrEnum]) -> tuple[str, ...]:
    """The values of ``enum`` as plain strings, in definition order (for ``click.Choice`` and messages)."""
    return tuple(m.value for m in enum)


def choose(enum: type[E], value: Any, name: str) -> E:
    """``value`` (a string or a member of ``enum``) as a member of ``enum``.

    Raises:
        PosekitError: naming the argument ``name``, what it got and the accepted values.
    """
    if isinstance(value, enum):
        return value
    if isinstance(value, str):
        try:
            return enum(value)
        except ValueError:
            pass
    raise PosekitError(f"{name}: unknown {name} {value!r}; expected one of {', '.join(repr(v) for v in names(enum))}")


def smooth_loss(method: Any, loss: Any) -> tuple[SmoothMethod, SmoothLoss]:
    """The smoothing method and its loss (``loss=None``: the method's default), validated together.

    Raises:
        PosekitError: for an unknown method or loss, or a loss the method does not support (naming both).
    """
    m = choose(SmoothMethod, method, "method")
    if loss is None:
        return m, SMOOTH_LOSSES[m][0]
    lo = choose(SmoothLoss, loss, "loss")
    if lo not in SMOOTH_LOSSES[m]:
        raise PosekitError(
            f"loss: loss {lo.value!r} does not go with method {m.value!r}; method {m.value!r} supports "
            f"{', '.join(repr(v.value) for v in SMOOTH_LOSSES[m])}"
        )
    return m, lo
