"""The ``posekit`` command line: a thin layer that parses, calls the API and prints.

Sub-commands are loaded lazily (``posekit --help`` imports no numba, OpenCV, torch or matplotlib). Each lives
in a module of this package and is registered in ``_COMMANDS`` as ``name -> "module:function"``. User errors
(:class:`posekit.errors.PosekitError`) print one line ``posekit <cmd>: error: ...`` in the command line's words
(the Python arguments an API message names become the command's options: ``topic=`` -> ``--topic``) and exit
with status 2; unexpected errors keep their traceback. Warnings print as one line ``posekit: warning: ...``
(no source file or line). An option that takes one value, given twice, is an error (``--topic given twice``),
for every command.
"""

from __future__ import annotations

import importlib
import sys
import warnings
from collections.abc import Sequence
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
    "compare": ("posekit.cli.compare", "compare", "One table (and box / violin plots) of saved eval results."),
    "path": ("posekit.cli.render", "path", "Design a camera path for rendering from keyframes."),
    "orbit": ("posekit.cli.render", "orbit", "A camera path circling a point while looking at it."),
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

    def resolve_command(
        self, ctx: click.Context, args: list[str]
    ) -> tuple[str | None, click.Command | None, list[str]]:
        name, cmd, rest = super().resolve_command(ctx, args)
        if cmd is not None:
            _refuse_repeats(cmd, rest)
        return name, cmd, rest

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


def _refuse_repeats(cmd: click.Command, args: Sequence[str]) -> None:
    """A PosekitError when an option of ``cmd`` that takes one value (not a flag, not ``multiple``) appears twice
    in ``args`` (click would keep the last one silently)."""
    from posekit.errors import PosekitError

    by_name: dict[str, click.Option] = {}
    for param in cmd.params:
        if isinstance(param, click.Option):
            for o in (*param.opts, *param.secondary_opts):
                by_name[o] = param
    seen: set[str] = set()
    i = 0
    while i < len(args):
        a = args[i]
        if a == "--":
            break
        p: click.Option | None = None
        attached = False
        if a.startswith("--"):
            p, attached = by_name.get(a.split("=", 1)[0]), "=" in a
        elif a.startswith("-") and len(a) > 1:
            p = by_name.get(a[:2])
            attached = len(a) > 2
            if p is not None and p.is_flag and attached:  # a cluster of short flags (-qv)
                p = None
        if p is not None and not p.is_flag and not p.count:
            if not p.multiple and p.name is not None:
                if p.name in seen:
                    raise PosekitError(f"{'/'.join(p.opts)} given twice (it takes one value)")
                seen.add(p.name)
            if not attached:
                i += max(p.nargs, 1)
        i += 1


def _show_warning(message: Any, category: Any, filename: str, lineno: int, file: Any = None,
                  line: str | None = None) -> None:
    """``warnings.showwarning`` of the command line: one line ``posekit: warning: MESSAGE`` on stderr."""
    from posekit.cli._common import cli_message

    text = " ".join(str(message).split())
    if not getattr(category, "__module__", "").startswith("posekit"):
        text = f"{category.__name__}: {text}"
    click.echo(f"posekit: warning: {cli_message(text, _current_command())}", err=True)


def _current_command() -> click.Command | None:
    ctx = click.get_current_context(silent=True)
    return ctx.command if ctx is not None else None


def _command(argv: Sequence[str] | None) -> click.Command | None:
    args = list(sys.argv[1:] if argv is None else argv)
    entry = _COMMANDS.get(args[0]) if args else None
    if entry is None:
        return None
    try:
        return getattr(importlib.import_module(entry[0]), entry[1])  # type: ignore[no-any-return]
    except Exception:  # noqa: BLE001 - only for the wording of a message
        return None


def main(argv: list[str] | None = None) -> Any:
    """Entry point of the ``posekit`` console script."""
    with warnings.catch_warnings():  # the CLI's warning lines, only while it runs (in-process callers keep theirs)
        warnings.showwarning = _show_warning
        return _main(argv)


def _main(argv: list[str] | None) -> Any:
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
        from posekit.cli._common import cli_message

        ctx_name = " ".join(sys.argv[1:2]) if argv is None else " ".join(argv[:1])
        text = cli_message(str(exc), _command(argv))
        click.echo(f"posekit {ctx_name}: error: {text}".replace("posekit : ", "posekit: "), err=True)
        sys.exit(2)
    except BrokenPipeError:
        sys.exit(0)
