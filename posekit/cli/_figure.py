"""The per-figure options that ``posekit plot`` and ``posekit eval --plot`` share, in one click decorator.

They do not reach the command's function: :func:`figure_kwargs` takes them from the click context (as
``read_options`` does), so a command adds them with one line.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from ._common import _meta, _store

UP_CHOICES = ("auto", "x", "-x", "y", "-y", "z", "-z")
_KEYS = ("plot_mode", "up", "error_axis", "color_min", "color_max", "color_percentile", "speed_min_dt", "dpi")


def figure_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--plot-mode``, ``--up``, ``--error-axis``, ``--color-min``, ``--color-max``, ``--color-percentile``,
    ``--speed-min-dt`` and ``--dpi``."""
    options = [
        click.option("--plot-mode", type=click.Choice(["xy", "xz", "yz", "xyz"]), default=None,
                     expose_value=False, callback=_store,
                     help="Path panel: a 2D projection on two world axes, or 3D (default xyz)."),
        click.option("--up", type=click.Choice(UP_CHOICES, case_sensitive=False), default=None, expose_value=False,
                     callback=_store,
                     help="The world's up axis for roll/pitch/yaw, so that turns show as yaw (default auto: -y for "
                          "KITTI and COLMAP, whose world is a camera's frame with y down; y for glTF; z otherwise)."),
        click.option("--error-axis", type=click.Choice(["time", "index", "distance"]), default=None,
                     expose_value=False, callback=_store,
                     help="eval --plot: errors over time (s), the pair index, or distance along the reference (m) "
                          "(default time)."),
        click.option("--color-min", type=float, default=None, expose_value=False, callback=_store,
                     help="eval --plot: bottom of the APE colour map, m (default: the smallest error)."),
        click.option("--color-max", type=float, default=None, expose_value=False, callback=_store,
                     help="eval --plot: top of the APE colour map, m (default: the largest error)."),
        click.option("--color-percentile", type=click.FloatRange(0, 100), default=None, expose_value=False,
                     callback=_store, help="eval --plot: top of the APE colour map at this percentile of the errors."),
        click.option("--speed-min-dt", type=float, default=None, expose_value=False, callback=_store,
                     help="Speeds over at least this many seconds, so near-duplicate stamps cannot spike "
                          "(default: half the median frame spacing)."),
        click.option("--dpi", type=click.FloatRange(10, 2400), default=None, expose_value=False, callback=_store,
                     help="Resolution of a PNG (default 100); .pdf and .svg are vector figures."),
    ]
    for opt in reversed(options):
        f = opt(f)
    return f


def figure_kwargs(format_name: str | None, evaluation: bool = False) -> dict[str, Any]:
    """The keyword arguments of :func:`posekit.plot.plot_trajectories` (``evaluation=False``) or
    :func:`posekit.plot.plot_evaluation` from the options given; ``format_name`` (the format of the first input,
    or of the reference) picks the up axis when ``--up`` is ``auto`` or left out. Raises for an option that the
    figure does not use."""
    from posekit.errors import PosekitError
    from posekit.plot import default_up

    meta = _meta()
    given = {k: meta[k] for k in _KEYS if meta.get(k) is not None}
    up = str(given.get("up", "auto")).lower()
    out: dict[str, Any] = {"mode": given.get("plot_mode", "xyz"), "up": default_up(format_name) if up == "auto" else up,
                           "min_dt": given.get("speed_min_dt"), "dpi": given.get("dpi", 100)}
    if out["min_dt"] is not None and not out["min_dt"] > 0:
        raise PosekitError(f"--speed-min-dt: expected a positive number of seconds, got {out['min_dt']}")
    eval_only = {"error_axis": "--error-axis", "color_min": "--color-min", "color_max": "--color-max",
                 "color_percentile": "--color-percentile"}
    if evaluation:
        if "color_max" in given and "color_percentile" in given:
            raise PosekitError("--color-max and --color-percentile: give one of them (both set the top of the "
                               "colour map)")
        out.update(error_axis=given.get("error_axis", "time"), color_min=given.get("color_min"),
                   color_max=given.get("color_max"), color_percentile=given.get("color_percentile"))
    else:
        extra = [flag for key, flag in eval_only.items() if key in given]
        if extra:
            raise PosekitError(f"{', '.join(extra)}: for the error figure of eval --plot (or plot --ref REF); "
                               "a plot of trajectories has no errors")
    return out


def format_of(path: str, fmt: str | None) -> str | None:
    """The format name of ``path`` (``fmt`` when given; TUM for stdin; None when it cannot be told)."""
    from posekit.io import detect_format

    if fmt:
        return fmt
    if path == "-":
        return "tum"
    try:
        return str(detect_format(path, None))
    except Exception:  # noqa: BLE001 - the reader reports an unreadable input itself
        return None


def check_figure(path: str | None, flag: str) -> None:
    """Before the work: the figure path's extension (``.png``, ``.pdf``, ``.svg``) when one is given, else that
    no figure option was given without it."""
    from posekit.errors import PosekitError

    if path is None:
        given = [k for k in _KEYS if _meta().get(k) is not None]
        if given:
            flags = ", ".join("--" + k.replace("_", "-") for k in given)
            raise PosekitError(f"{flags}: options of the figure; give {flag} FILE too")
        return
    from posekit.plot import _check_path

    try:
        _check_path(path)
    except PosekitError as exc:
        raise PosekitError(f"{flag}: {exc}") from None
