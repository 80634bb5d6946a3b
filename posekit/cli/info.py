"""The ``info`` command: what each trajectory file holds."""

from __future__ import annotations

from typing import Any

import click

from ._common import _meta, check_times_options, json_option, print_json, read_options


def _line(d: dict[str, Any]) -> str:
    head = f"{d['path']}: {d['format']}" + (f" topic {d['topic']}" if d["topic"] else "")
    if d["frames"] is None:  # a bag of several pose topics: one block per topic
        return head + "".join("\n  " + _line({**t, "path": "topic", "format": t["type"], "topic": t["name"],
                                               "topics": []}).replace("\n", "\n  ") for t in d["topics"])
    rate = f"{d['rate_hz']:.3f} Hz" if d["rate_hz"] is not None else "-"
    # a KITTI file without times has frames but no duration or rate: its frame index is not a time
    timing = (f"duration {d['duration_s']:.3f} s, mean rate {rate}" if d["duration_s"] is not None else
              "no times (no duration or rate; give --times FILE or --fps-in RATE)")
    body = (
        f"  frames {d['frames']}, {timing}, path length "
        f"{d['path_length_m']:.4f} m, total rotation {d['total_rotation_deg']:.2f} deg\n"
        f"  repeated stamps {d['repeated_stamps']}, unordered stamps {d['unordered_stamps']}, times "
        f"{'yes' if d['has_times'] else 'no (frame index)'}, covariance {'yes' if d['has_covariance'] else 'no'}"
    )
    # with --topic X: X's figures only (the bag's other topics are not listed again)
    topics = "" if d["topic"] else "".join(f"\n  topic {t['name']} ({t['type']}, {t['count']} msgs)"
                                           for t in d["topics"])
    return head + "\n" + body + topics


def _ros1_names(d: dict[str, Any]) -> dict[str, Any]:
    """A ROS 1 bag's message types as ROS 1 names them (``geometry_msgs/PoseStamped``; posekit.io.ros lists them
    the ROS 2 way, ``geometry_msgs/msg/PoseStamped``)."""
    if d["format"] != "rosbag" or not str(d["path"]).lower().endswith(".bag"):
        return d
    return {**d, "topics": [{**t, "type": str(t["type"]).replace("/msg/", "/", 1)} for t in d["topics"]]}


@click.command("info")
@click.argument("files", metavar="FILE...", nargs=-1, required=True, type=str)
@click.option("--from", "from_fmt", type=str, default=None, help="Format of the files (default: detect).")
@read_options()
@json_option
def info(files: tuple[str, ...], from_fmt: str | None, as_json: bool) -> None:
    """What each trajectory file holds: format, frames, duration, mean rate, path length, total rotation,
    repeated and unordered stamps, covariance; for a bag, each pose topic with its type and count (ROS 1
    bags with ROS 1 type names); with --topic, that topic's figures only. A KITTI file without times
    (no --times FILE, no times.txt beside it, no --fps-in RATE) has frames but no duration or rate.

    \b
    Example:
      posekit info groundtruth.txt est.tum
      posekit info recording.bag --topic /tf:world.camera --json

    \b
    --json prints one object per file, one per line: {"path", "format", "topic", "frames", "duration_s"
    (null without times), "rate_hz", "path_length_m", "total_rotation_deg", "repeated_stamps",
    "unordered_stamps", "has_times", "has_covariance", "topics": [{"name", "type", "count"}]}.
    """
    from posekit.io.info import describe

    meta = _meta()
    check_times_options(meta)
    options: dict[str, Any] = {}
    for d in (_ros1_names(describe(f, from_fmt, **_options(f, from_fmt, meta, options)).to_dict()) for f in files):
        if as_json:
            print_json(d)
        else:
            click.echo(_line(d))


def _options(path: str, fmt: str | None, meta: dict[str, Any], base: dict[str, Any]) -> dict[str, Any]:
    from posekit.io import detect_format, get_format

    f = get_format(detect_format(path, fmt))
    options = dict(base)
    if meta.get("topic") is not None and "topic" in f.read_options:
        options["topic"] = meta["topic"]
    if meta.get("kitti_times") is not None and "times" in f.read_options:
        options["times"] = meta["kitti_times"]
    if meta.get("fps_in") is not None and "fps" in f.read_options:
        options["fps"] = meta["fps_in"]
    return options
