"""The ``posekit`` command line: a thin layer that parses, calls the API and prints.

Sub-commands are loaded lazily (``posekit --help`` imports no numba, OpenCV, torch or matplotlib). Each lives
in a module of this package and is registered in ``_COMMANDS`` as ``name -> "module:function"``. User errors
(:class:`posekit.errors.PosekitError`) print one line ``posekit <cmd>: error: ...`` and exit with status 2;
unexpected errors keep their traceback.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any

import click

# name -> (module, attribute, one-line help shown by `posekit --help` without importing the module)
_COMMANDS: dict[str, tuple[str, str, str]] = {
    "synth": ("posekit.cli.commands", "synth", "Render a synthetic scene folder from a scene spec."),
    "estimate": ("posekit.cli.commands", "estimate", "Estimate camera poses from a scene folder's images."),
    "scene": ("posekit.cli.scene", "scene", "Write the scene.json of a folder of your own images."),
    "interpolate": ("posekit.cli.commands", "interpolate", "Resample a trajectory (SLERP, SQUAD or spline)."),
    "convert": ("posekit.cli.commands", "convert", "Convert a trajectory between file formats."),
    "eval": ("posekit.cli.commands", "eval_cmd", "APE / RPE of an estimated trajectory against a reference."),
    "plot": ("posekit.cli.commands", "plot", "Plot one or more trajectories to a PNG."),
    "smooth": ("posekit.cli.smoothing", "smooth", "Smooth a jittery trajectory into a camera path."),
    "average": ("posekit.cli.smoothing", "average", "Average several estimates of one trajectory frame by frame."),
    "info": ("posekit.cli.info", "info", "What trajectory files hold: frames, rate, stamps, bag topics."),
    "demo": ("posekit.cli.smoothing", "demo", "Run the whole pipeline on the default synthetic scene."),
    "regress": ("posekit.cli.regress", "regress", "Check a pose estimator on a suite of synthetic scenes."),
    "graph": ("posekit.cli.graph", "graph", "Rotation averaging: absolute camera rotations from a view graph."),
}


class _LazyGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(_COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        entry = _COMMANDS.get(cmd_name)
        if entry is None:
            return None
        module, attr, _ = entry
        return getattr(importlib.import_module(module), attr)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, help_) for name, (_, _, help_) in _COMMANDS.items()]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="posekit")
def cli() -> None:
    """posekit: camera orientation with quaternions.

    Quaternions are [w, x, y, z]; trajectories hold world_from_cam poses. Run `posekit COMMAND --help`
    for each command's options and an example.
    """


def main(argv: list[str] | None = None) -> Any:
    """Entry point of the ``posekit`` console script."""
    from posekit.errors import PosekitError

    try:
        return cli.main(args=argv, prog_name="posekit", standalone_mode=False)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.exceptions.Abort:
        click.echo("Aborted.", err=True)
        sys.exit(130)
    except click.ClickException as exc:
        exc.show()
        sys.exit(2)
    except PosekitError as exc:
        ctx_name = " ".join(sys.argv[1:2]) if argv is None else " ".join(argv[:1])
        click.echo(f"posekit {ctx_name}: error: {exc}".replace("posekit : ", "posekit: "), err=True)
        sys.exit(2)
    except BrokenPipeError:
        sys.exit(0)
