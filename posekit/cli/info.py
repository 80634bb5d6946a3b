"""The ``info`` command: what each trajectory file holds."""

from __future__ import annotations

from typing import Any

import click

from ._common import _meta, check_times_options, json_option, print_json, read_options


def _line(d: dict[str, Any]) -> str:
    return _block(d) + "".join("\n" + _tree_text(tree) for tree in d.get("tf_trees") or [])


def _tree_text(tree: dict[str, Any]) -> str:
    """A TF tree drawn parent to children (:meth:`posekit.io.ros.TfTreeInfo.lines`)."""
    from posekit.io.ros import TfLinkInfo, TfTreeInfo

    info = TfTreeInfo(tree["tf_topic"], tree["frames"], tree["roots"], [TfLinkInfo(**lk) for lk in tree["links"]])
    n_static = sum(lk["static"] for lk in tree["links"])
    head = (f"  TF tree of {tree['tf_topic']} and /tf_static: {len(tree['frames'])} frames, "
            f"{len(tree['links']) - n_static} dynamic and {n_static} static links")
    return head + "".join("\n    " + line for line in info.lines())


def _block(d: dict[str, Any]) -> str:
    head = f"{d['path']}: {d['format']}" + (f" topic {d['topic']}" if d["topic"] else "")
    if d["frames"] is None:  # a bag of several pose topics: one block per topic, with its count
        def counted(t: dict[str, Any]) -> str:
            return f"{t['name']} ({t['count']} {'poses' if ':' in t['name'] else 'msgs'})"

        return head + "".join("\n  " + (_block({**t, "path": "topic", "format": t["type"], "topic": counted(t),
                                                 "topics": []}).replace("\n", "\n  ") if "error" not in t else
                                         f"topic: {t['type']} topic {counted(t)}\n    cannot be read: {t['error']}")
                              for t in d["topics"])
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
    def ros1(t: dict[str, Any]) -> dict[str, Any]:
        out = {**t, "type": str(t["type"]).replace("/msg/", "/", 1)}
        if "error" in t:
            out["error"] = str(t["error"]).replace(str(t["type"]), out["type"])
        return out

    return {**d, "topics": [ros1(t) for t in d["topics"]]}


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
    A bag without --topic is read once: every pose topic and TF chain with its figures, then each TF
    tree drawn parent to children, each link static or dynamic with its transforms and rate.

    \b
    Example:
      posekit info groundtruth.txt est.tum
      posekit info recording.bag --topic /tf:world.camera --json

    \b
    --json prints one object per file, one per line: {"path", "format", "topic", "frames", "duration_s"
    (null without times), "rate_hz", "path_length_m", "total_rotation_deg", "repeated_stamps",
    "unordered_stamps", "has_times", "has_covariance", "topics": [{"name", "type", "count"}]}; a bag
    without --topic adds "tf_trees": [{"tf_topic", "frames", "roots", "links": [{"parent", "child",
    "static", "topic", "count", "rate_hz", "first_s", "last_s"}]}], and each of its topics holds its
    figures (or "error" when it cannot be read).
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
