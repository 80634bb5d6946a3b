"""Saved evaluation results and their comparison: ``posekit eval --save-results`` and ``posekit compare``.

A results file keeps everything a later table or figure needs (:func:`results_dict`):

* ``"posekit_results"``: the format version (1); ``"label"``: the run's label (``eval --label``; null: none);
* ``"estimate"``, ``"reference"`` (and their topics), ``"options"``: the input names and every eval option;
* ``"alignment"``: ``{"method", "rotation" (3x3 rows), "translation" (m), "scale", "frames"}``;
* ``"metrics"``: ``posekit eval --json``'s object, with the full statistics (rmse, mean, median, std, min, max,
  sse) of APE and RPE;
* ``"errors"``: the per-pair errors with their stamps and the reference's path length from the start (m):
  ``"ape"``: ``timestamps``, ``distance_m``, ``trans_m``, ``rot_deg``; ``"rpe"``: ``pairs`` ``(K, 2)``,
  ``timestamps`` (at j), ``distance_m`` (at i), ``trans_m``, ``rot_deg``; with ``--kitti``, ``"kitti"``: one row
  per segment (``first_frame``, ``last_frame``, ``length_m``, ``trans_pct``, ``rot_deg_per_100m``,
  ``speed_mps``, ``timestamps``, ``distance_m``); with ``--segments``, ``"segments"``: ``{"L": {...}}`` per
  length ``L`` (m, ``f"{L:g}"``) with ``pairs``, ``timestamps``, ``distance_m`` and the six error arrays.

A ``.json`` file holds all of it as JSON; a ``.npz`` file holds the arrays as ``errors/<metric>/<name>`` (and
``errors/segments/<L>/<name>``) and the rest as the JSON string ``meta``. :func:`load_results` reads either.

**Labels and grouping.** :func:`compare_table` groups runs by label, the one stored by ``eval --label NAME``, else
the results file's stem. A group of one run shows its value; a group of several (trials of one estimator) shows
``mean ± std`` (population) and ``median (min, max)`` over its runs, as rpg_trajectory_evaluation does for trials.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import PosekitError

__all__ = ["RunResults", "results_dict", "check_results_path", "check_plot_path", "save_results", "load_results",
           "compare_table", "compare_rows", "plot_results", "TABLE_FORMATS", "TABLE_STATS"]

VERSION = 1
TABLE_FORMATS = ("markdown", "csv", "latex")
TABLE_STATS = ("rmse", "mean", "median", "std", "min", "max")
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


# ---------------------------------------------------------------------------------------------- saving
def _path_lengths(p: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


def results_dict(result: Any, ref: Any, *, estimate: str, reference: str, label: str | None = None,
                 options: dict[str, Any] | None = None, **extra: Any) -> dict[str, Any]:
    """The results document (module docstring) of an :class:`posekit.evaluate.EvalResult`.

    Args:
        result: the EvalResult; ``ref``: the reference Trajectory it was computed against (for path lengths).
        estimate, reference: the input names; ``label``: the run's label (None: none).
        options: the eval options to record; ``extra``: further top-level keys (topics, counts).
    """
    a = result.ape.association
    dist = _path_lengths(ref.positions[a.ref_index])
    metrics = result.to_dict()
    for m in ("ape", "rpe"):
        metrics[m] = {k: v.to_full_dict() for k, v in getattr(result, m).stats.items()}
    rp = result.rpe.pairs
    errors: dict[str, Any] = {
        "ape": {"timestamps": result.ape.timestamps, "distance_m": dist, "trans_m": result.ape.trans_m,
                "rot_deg": result.ape.rot_deg},
        "rpe": {"pairs": rp, "timestamps": result.rpe.timestamps, "distance_m": dist[rp[:, 0]],
                "trans_m": result.rpe.trans_m, "rot_deg": result.rpe.rot_deg},
    }
    if result.kitti is not None:
        k = result.kitti
        errors["kitti"] = {"first_frame": k.first_frame, "last_frame": k.last_frame, "length_m": k.length_m,
                           "trans_pct": 100.0 * k.trans_err, "rot_deg_per_100m": np.rad2deg(k.rot_err) * 100.0,
                           "speed_mps": k.speed_mps, "timestamps": k.timestamps, "distance_m": k.distance_m}
    if result.segments is not None:
        errors["segments"] = {
            f"{s.length_m:g}": {"pairs": s.pairs, "timestamps": s.timestamps, "distance_m": s.distance_m,
                                "trans_m": s.trans_m, "trans_pct": s.trans_pct, "rot_deg": s.rot_deg,
                                "rot_deg_per_m": s.rot_deg_per_m, "yaw_deg": s.yaw_deg,
                                "gravity_deg": s.gravity_deg}
            for s in result.segments.segments}
    return {"posekit_results": VERSION, "label": label, "estimate": estimate, "reference": reference, **extra,
            "options": dict(options or {}), "alignment": result.alignment.to_dict(), "metrics": metrics,
            "errors": errors}


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.generic):
        return _plain(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _suffix(path: str | os.PathLike[str], allowed: Sequence[str], what: str) -> str:
    suf = Path(path).suffix.lower()
    if suf not in allowed:
        raise PosekitError(f"{path}: {what} must end in {' or '.join(allowed)}, got {suf or 'no extension'!r}")
    if Path(path).is_dir():
        raise PosekitError(f"{path}: is a folder, expected a {what} file path")
    return suf


def check_results_path(path: str | os.PathLike[str]) -> None:
    """Refuse a results path that is not ``.json`` / ``.npz`` (before any work)."""
    _suffix(path, (".json", ".npz"), "a results file")


def check_plot_path(path: str | os.PathLike[str]) -> None:
    """Refuse a figure path that is not ``.png`` / ``.pdf`` / ``.svg`` (before any work)."""
    _suffix(path, PLOT_SUFFIXES, "a figure")


def save_results(doc: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write a results document (:func:`results_dict`) atomically, as ``.json`` or ``.npz`` by the extension."""
    from .io._common import atomic_write_bytes, atomic_write_text

    suf = _suffix(path, (".json", ".npz"), "a results file")
    if suf == ".json":
        return atomic_write_text(path, json.dumps(_plain(doc), indent=1, allow_nan=False) + "\n")
    arrays: dict[str, np.ndarray] = {}
    meta = {k: v for k, v in doc.items() if k != "errors"}
    for metric, cols in doc["errors"].items():
        if metric == "segments":
            for length, sub in cols.items():
                for name, arr in sub.items():
                    arrays[f"errors/segments/{length}/{name}"] = np.asarray(arr)
        else:
            for name, arr in cols.items():
                arrays[f"errors/{metric}/{name}"] = np.asarray(arr)
    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.array(json.dumps(_plain(meta), allow_nan=False)), **arrays)  # type: ignore[arg-type]
    return atomic_write_bytes(path, buf.getvalue())


@dataclass
class RunResults:
    """One loaded results file: ``doc`` as :func:`results_dict` wrote it (arrays as numpy arrays)."""

    path: Path
    doc: dict[str, Any]
    label: str = field(default="")

    @property
    def metrics(self) -> dict[str, Any]:
        return self.doc["metrics"]  # type: ignore[no-any-return]

    @property
    def errors(self) -> dict[str, Any]:
        return self.doc["errors"]  # type: ignore[no-any-return]


def _arrays(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _arrays(v) for k, v in d.items()}
    return np.asarray(d, dtype=np.float64) if isinstance(d, list) else d


def load_results(path: str | os.PathLike[str]) -> RunResults:
    """Read a ``.json`` or ``.npz`` results file of ``posekit eval --save-results``.

    Raises:
        PosekitError: naming the file when it is missing, not a results file or of another version.
    """
    p = Path(path)
    suf = _suffix(p, (".json", ".npz"), "a results file")
    if not p.is_file():
        raise PosekitError(f"{p}: no such results file")
    try:
        if suf == ".json":
            doc = json.loads(p.read_text(encoding="utf-8"))
            if isinstance(doc, dict) and isinstance(doc.get("errors"), dict):
                doc["errors"] = _arrays(doc["errors"])
        else:
            with np.load(p, allow_pickle=False) as z:
                doc = json.loads(str(z["meta"]))
                errors: dict[str, Any] = {}
                for key in z.files:
                    if not key.startswith("errors/"):
                        continue
                    parts = key.split("/")[1:]
                    node = errors
                    for part in parts[:-1]:
                        node = node.setdefault(part, {})
                    node[parts[-1]] = z[key]
                doc["errors"] = errors
    except (ValueError, OSError, KeyError, json.JSONDecodeError) as exc:
        raise PosekitError(f"{p}: not a posekit results file ({exc})") from None
    if not isinstance(doc, dict) or "posekit_results" not in doc:
        raise PosekitError(f"{p}: not a posekit results file (no 'posekit_results' key); write one with "
                           "posekit eval ... --save-results FILE.json")
    if doc["posekit_results"] != VERSION:
        raise PosekitError(f"{p}: results format version {doc['posekit_results']!r}, this posekit reads {VERSION}")
    for key in ("metrics", "errors"):
        if not isinstance(doc.get(key), dict):
            raise PosekitError(f"{p}: not a posekit results file (no {key!r} object)")
    return RunResults(p, doc, str(doc.get("label") or p.stem))


# ---------------------------------------------------------------------------------------------- the table
def _run_values(run: RunResults, stat: str) -> dict[str, float]:
    """``column name -> value`` of one run, in table order."""
    m = run.metrics
    out: dict[str, float] = {}
    for metric in ("ape", "rpe"):
        for key, unit in (("trans_m", "m"), ("rot_deg", "deg")):
            if metric in m and key in m[metric]:
                out[f"{metric.upper()} {'trans' if key == 'trans_m' else 'rot'} {stat} [{unit}]"] = \
                    float(m[metric][key][stat])
    if "kitti" in m:
        out["KITTI trans [%]"] = float(m["kitti"]["trans_pct"])
        out["KITTI rot [deg/100m]"] = float(m["kitti"]["rot_deg_per_100m"])
    if "segments" in m:
        for length, row in m["segments"]["lengths"].items():
            short = f"{float(length):.3g}"
            out[f"seg {short} m trans {stat} [%]"] = float(row["trans_pct"][stat])
            out[f"seg {short} m rot {stat} [deg/m]"] = float(row["rot_deg_per_m"][stat])
    return out


def _groups(runs: Sequence[RunResults]) -> dict[str, list[RunResults]]:
    groups: dict[str, list[RunResults]] = {}
    for r in runs:
        groups.setdefault(r.label, []).append(r)
    return groups


def compare_rows(runs: Sequence[RunResults], stat: str = "rmse") -> tuple[list[str], list[dict[str, Any]]]:
    """``(columns, rows)``: one row per label, ``{"label", "runs", COLUMN: [values over the group's runs]}``.

    Columns are the union over the runs, in first-seen order; a run without a column gives no value for it.
    """
    if stat not in TABLE_STATS:
        raise PosekitError(f"stat: expected one of {', '.join(TABLE_STATS)}, got {stat!r}")
    if not runs:
        raise PosekitError("compare: no results to compare")
    columns: list[str] = []
    rows = []
    for label, members in _groups(runs).items():
        row: dict[str, Any] = {"label": label, "runs": len(members)}
        for run in members:
            for col, v in _run_values(run, stat).items():
                if col not in columns:
                    columns.append(col)
                row.setdefault(col, []).append(v)
        rows.append(row)
    return columns, rows


def _summary(values: list[float]) -> dict[str, float]:
    v = np.asarray(values, dtype=np.float64)
    return {"mean": float(v.mean()), "std": float(v.std()), "median": float(np.median(v)), "min": float(v.min()),
            "max": float(v.max())}


def _num(v: float, digits: int) -> str:
    return f"{v:.{digits}g}"


def _cell(values: list[float] | None, digits: int, latex: bool) -> str:
    if not values:
        return "–" if not latex else "--"
    if len(values) == 1:
        return _num(values[0], digits)
    s = _summary(values)
    pm = r"$\pm$" if latex else "±"
    return (f"{_num(s['mean'], digits)} {pm} {_num(s['std'], digits)}, "
            f"{_num(s['median'], digits)} ({_num(s['min'], digits)}, {_num(s['max'], digits)})")


_LATEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
          "}": r"\}", "~": r"\textasciitilde{}", "^": r"\^{}"}


def _latex_escape(text: str) -> str:
    return "".join(_LATEX.get(ch, ch) for ch in text)


def compare_table(runs: Sequence[RunResults], fmt: str = "markdown", stat: str = "rmse", digits: int = 4) -> str:
    """One table of the runs: a row per label, a column per metric (APE / RPE ``stat``, KITTI, segments).

    ``fmt``: ``"markdown"`` or ``"latex"`` (a ``tabular``), cells as in the module docstring (``digits``
    significant digits); ``"csv"``: for each metric the columns ``METRIC mean``, ``std``, ``median``, ``min``,
    ``max`` over the group's runs (a group of one: its value, std 0).
    """
    if fmt not in TABLE_FORMATS:
        raise PosekitError(f"format: expected one of {', '.join(TABLE_FORMATS)}, got {fmt!r}")
    if not isinstance(digits, int) or digits < 1:
        raise PosekitError(f"digits: expected a whole number ≥ 1, got {digits!r}")
    columns, rows = compare_rows(runs, stat)
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["label", "runs"] + [f"{c} {k}" for c in columns for k in ("mean", "std", "median", "min", "max")])
        for row in rows:
            cells: list[Any] = [row["label"], row["runs"]]
            for c in columns:
                s = _summary(row[c]) if row.get(c) else None
                cells += [repr(s[k]) if s else "" for k in ("mean", "std", "median", "min", "max")]
            w.writerow(cells)
        return buf.getvalue()
    latex = fmt == "latex"
    head = ["label", "runs", *columns]
    body = [[row["label"], str(row["runs"]), *[_cell(row.get(c), digits, latex) for c in columns]] for row in rows]
    if latex:
        lines = [r"\begin{tabular}{l" + "r" * (len(head) - 1) + "}", r"\hline",
                 " & ".join(_latex_escape(h) for h in head) + r" \\", r"\hline"]
        lines += [" & ".join([_latex_escape(r[0]), *r[1:]]) + r" \\" for r in body]
        lines += [r"\hline", r"\end{tabular}"]
        return "\n".join(lines) + "\n"
    esc = [[c.replace("|", r"\|") for c in r] for r in [head, *body]]
    lines = ["| " + " | ".join(esc[0]) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in esc[1:]]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------- the figure
_PANELS = (("ape", "trans_m", "APE translation [m]"), ("ape", "rot_deg", "APE rotation [deg]"),
           ("rpe", "trans_m", "RPE translation [m]"), ("rpe", "rot_deg", "RPE rotation [deg]"))


def _pooled(members: Iterable[RunResults], *keys: str) -> np.ndarray:
    parts = []
    for r in members:
        node: Any = r.errors
        for k in keys:
            node = node.get(k) if isinstance(node, dict) else None
            if node is None:
                break
        if node is not None:
            parts.append(np.asarray(node, dtype=np.float64))
    return np.concatenate(parts) if parts else np.empty(0)


def plot_results(runs: Sequence[RunResults], path: str | os.PathLike[str]) -> Path:
    """Box and violin plots of the runs' per-pair errors, one box / violin per label (its runs pooled), for APE
    and RPE translation and rotation; and grouped box plots per segment length for KITTI (% and deg/100 m) and
    rpg segments (% and deg/m) when the runs have them. ``.png``, ``.pdf`` or ``.svg`` by the extension, written
    atomically."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from .io._common import atomic_write_bytes

    suf = _suffix(path, PLOT_SUFFIXES, "a figure")
    if not runs:
        raise PosekitError("compare: no results to plot")
    groups = _groups(runs)
    labels = list(groups)
    length_panels: list[tuple[str, str, str]] = []
    if any("kitti" in r.errors for r in runs):
        length_panels += [("kitti", "trans_pct", "KITTI translation [%]"),
                          ("kitti", "rot_deg_per_100m", "KITTI rotation [deg/100 m]")]
    if any("segments" in r.errors for r in runs):
        length_panels += [("segments", "trans_pct", "relative translation [%]"),
                          ("segments", "rot_deg_per_m", "relative rotation [deg/m]")]
    n_rows = len(_PANELS) + len(length_panels)
    width = max(7.0, 1.1 * len(labels) * 2 + 2.5)
    fig = Figure(figsize=(width, 2.3 * n_rows), layout="constrained")
    FigureCanvasAgg(fig)
    colours = [f"C{i % 10}" for i in range(len(labels))]
    grid = fig.add_gridspec(n_rows, 2)
    for row, (metric, key, title) in enumerate(_PANELS):
        data = [_pooled(groups[lb], metric, key) for lb in labels]
        for col, kind in enumerate(("box", "violin")):
            ax = fig.add_subplot(grid[row, col])
            pos = [i + 1 for i, d in enumerate(data) if d.size]
            vals = [d for d in data if d.size]
            if vals and kind == "box":
                bp = ax.boxplot(vals, positions=pos, widths=0.6, patch_artist=True, showfliers=False,
                                medianprops={"color": "black"})
                for patch, i in zip(bp["boxes"], pos, strict=True):
                    patch.set_facecolor(colours[i - 1])
                    patch.set_alpha(0.5)
            elif vals:
                vp = ax.violinplot(vals, positions=pos, widths=0.8, showmedians=True)
                for part in ("cmedians", "cmins", "cmaxes", "cbars"):
                    vp[part].set_color("black")
                    vp[part].set_linewidth(0.8)
                for body, i in zip(list(vp["bodies"]), pos, strict=True):  # type: ignore[call-overload]
                    body.set_facecolor(colours[i - 1])
                    body.set_alpha(0.5)
            ax.set_xticks(range(1, len(labels) + 1), labels, rotation=20 if len(labels) > 3 else 0)
            ax.set_title(f"{title} ({kind})", fontsize=10)
            ax.grid(True, axis="y", alpha=0.3)
            ax.tick_params(labelsize=9)
    for k, (metric, key, title) in enumerate(length_panels):
        ax = fig.add_subplot(grid[len(_PANELS) + k, :])
        lengths: list[str] = []
        for r in runs:
            if metric == "kitti" and "kitti" in r.errors:
                for L in np.unique(np.asarray(r.errors["kitti"]["length_m"])):
                    if f"{L:g}" not in lengths:
                        lengths.append(f"{L:g}")
            elif metric == "segments" and "segments" in r.errors:
                lengths += [L for L in r.errors["segments"] if L not in lengths]
        lengths.sort(key=float)
        n_lab = len(labels)
        w = 0.8 / n_lab
        for gi, lb in enumerate(labels):
            vals, where = [], []
            for li, L in enumerate(lengths):
                if metric == "kitti":
                    parts = [np.asarray(r.errors["kitti"][key])[np.asarray(r.errors["kitti"]["length_m"]) == float(L)]
                             for r in groups[lb] if "kitti" in r.errors]
                else:
                    parts = [np.asarray(r.errors["segments"][L][key]) for r in groups[lb]
                             if "segments" in r.errors and L in r.errors["segments"]]
                d = np.concatenate(parts) if parts else np.empty(0)
                if d.size:
                    vals.append(d)
                    where.append(li + 1 - 0.4 + w * (gi + 0.5))
            if vals:
                bp = ax.boxplot(vals, positions=where, widths=w * 0.85, patch_artist=True, showfliers=False,
                                medianprops={"color": "black"})
                for patch in bp["boxes"]:
                    patch.set_facecolor(colours[gi])
                    patch.set_alpha(0.5)
                bp["boxes"][0].set_label(lb)
        ax.set_xticks(range(1, len(lengths) + 1), [f"{float(L):.3g}" for L in lengths])
        ax.set_xlim(0.5, len(lengths) + 0.5)
        ax.set_xlabel("segment length [m]", fontsize=9)
        ax.set_title(title, fontsize=10)
        ax.grid(True, axis="y", alpha=0.3)
        ax.tick_params(labelsize=9)
        if n_lab > 1:
            ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    buf = io.BytesIO()
    fig.savefig(buf, format=suf[1:], dpi=150)
    return atomic_write_bytes(path, buf.getvalue())
