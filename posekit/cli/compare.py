"""The ``compare`` command: one table (and box / violin plots) of many saved eval results (evo_res's job)."""

from __future__ import annotations

import click

from posekit.errors import PosekitError

from ._common import check_not_input


@click.command("compare")
@click.argument("results", metavar="RESULTS...", nargs=-1, required=True, type=str)
@click.option("--format", "fmt", type=click.Choice(["markdown", "csv", "latex"]), default="markdown",
              show_default=True, help="Table format.")
@click.option("--stat", type=click.Choice(["rmse", "mean", "median", "std", "min", "max"]), default="rmse",
              show_default=True, help="The statistic of the per-pair APE / RPE / segment errors each run gives.")
@click.option("--digits", type=click.IntRange(min=1), default=4, show_default=True,
              help="Significant digits of the markdown and LaTeX cells.")
@click.option("-o", "--output", "out", type=str, default=None, help="Write the table to FILE instead of stdout.")
@click.option("--plot", "plot_path", type=str, default=None,
              help="Also save box and violin plots per metric (and per segment length with --kitti / --segments "
                   "results) to FILE.png, .pdf or .svg.")
def compare(results: tuple[str, ...], fmt: str, stat: str, digits: int, out: str | None,
            plot_path: str | None) -> None:
    """Compare saved evaluation results (posekit eval --save-results) in one table.

    One row per label, one column per metric: APE and RPE translation / rotation (--stat of each run's
    per-pair errors), the KITTI metric (% and deg/100 m) and rpg's segments (% and deg/m per length) where the
    runs have them. Runs are grouped by the label that eval --label stored (else the results file's stem):
    a group of several runs (trials of one estimator) shows mean ± std and median (min, max) over its runs.
    CSV gives, per metric, the columns mean, std, median, min and max.

    \b
    Example:
      posekit eval orb.tum gt.tum --align se3 --save-results orb.json
      posekit eval vio_1.tum gt.tum --align posyaw --save-results vio_1.json --label VIO
      posekit eval vio_2.tum gt.tum --align posyaw --save-results vio_2.json --label VIO
      posekit compare orb.json vio_1.json vio_2.json --format latex --plot box.pdf
    """
    from posekit.io._common import atomic_write_text
    from posekit.results import check_plot_path, compare_table, load_results, plot_results

    if plot_path is not None:
        check_plot_path(plot_path)
        check_not_input(plot_path, list(results))
    if out is not None:
        check_not_input(out, list(results))
        if plot_path is not None and out == plot_path:
            raise PosekitError(f"-o and --plot: both name {out}")
    runs = [load_results(r) for r in results]
    table = compare_table(runs, fmt=fmt, stat=stat, digits=digits)
    if plot_path is not None:
        plot_results(runs, plot_path)
    if out is None:
        click.echo(table, nl=False)
    else:
        atomic_write_text(out, table)
