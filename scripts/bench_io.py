"""Benchmark: write + read 100,000 poses in every posekit.io format (target: under 1 s per format), and issue 30's
1,000,000 TUM lines against numpy.

Reference in the same run: numpy's own text round trip of the same numbers (``np.savetxt`` + ``np.loadtxt`` of the
``(N, 8)`` TUM table) for the text formats, ``json.dumps``/``json.loads`` of the same lists for JSON, and
pycolmap's own ``Reconstruction.write_text`` + ``Reconstruction(path)`` (with the model already built) for COLMAP.

Issue 30 (``million()``): a 1,000,000-line TUM file read by ``read_trajectory`` against ``np.loadtxt`` of the same
file (target: at most 0.5x), written by ``write_trajectory`` (TUM, EuRoC, KITTI) against ``np.savetxt`` of the same
``(N, 8)`` numbers with the TUM writer's formats (target: at most 0.5x), and ``posekit convert`` of the file to TUM
and to EuRoC (a fresh interpreter; its imports counted, its start not) against ``np.loadtxt`` + ``np.savetxt``
(target: less). Prints markdown tables of medians over ``--repeat`` runs; ``main()`` returns them.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _bench import machine, median_time  # noqa: E402

from posekit import quat as Q  # noqa: E402
from posekit.io import read_trajectory, write_trajectory  # noqa: E402
from posekit.pose import Pose  # noqa: E402
from posekit.trajectory import Trajectory  # noqa: E402

FILES = {"tum": "t.tum", "kitti": "t.kitti", "euroc": "t.csv", "json": "t.json", "colmap": "model"}


def _median_time(fn, repeat: int) -> float:
    return median_time(fn, repeat=repeat, warmup=0)


def _reference(fmt: str, traj: Trajectory, folder: Path, repeat: int) -> tuple[str, float]:
    data = np.column_stack([traj.timestamps, traj.positions, Q.to_xyzw(traj.quats)])
    if fmt == "json":
        lists = {"t": traj.timestamps.tolist(), "q": traj.quats.tolist(), "p": traj.positions.tolist()}

        def run() -> None:
            (folder / "ref.json").write_text(json.dumps(lists))
            json.loads((folder / "ref.json").read_text())

        return "json.dumps+loads", _median_time(run, repeat)
    if fmt == "colmap":
        import pycolmap

        rec = pycolmap.Reconstruction()
        cam = pycolmap.Camera.create_from_model_id(1, pycolmap.CameraModelId.SIMPLE_PINHOLE, 500.0, 640, 480)
        rec.add_camera_with_trivial_rig(cam)
        cfw = traj.cam_from_world
        xyzw = Q.to_xyzw(cfw.quat)
        for k in range(len(traj)):
            rigid = pycolmap.Rigid3d(pycolmap.Rotation3d(xyzw[k]), cfw.translation[k])
            rec.add_image_with_trivial_frame(pycolmap.Image(name=f"{k:06d}.png", camera_id=1, image_id=k + 1), rigid)
        out = folder / "refmodel"
        out.mkdir(exist_ok=True)

        def run() -> None:
            rec.write_text(str(out))
            pycolmap.Reconstruction(str(out))

        return "pycolmap write_text+read (model prebuilt)", _median_time(run, repeat)
    cols = 12 if fmt == "kitti" else 8
    arr = np.tile(data, (1, 2))[:, :cols] if cols == 12 else data

    def run() -> None:
        np.savetxt(folder / "ref.txt", arr, fmt="%.9f", delimiter="," if fmt == "euroc" else " ")
        np.loadtxt(folder / "ref.txt", delimiter="," if fmt == "euroc" else None)

    return f"np.savetxt+loadtxt ({cols} cols)", _median_time(run, repeat)


def main(n: int = 100_000, repeat: int = 3, million_n: int = 1_000_000) -> str:
    """Both tables (``million_n=0``: the 100,000-pose table only)."""
    out = formats(n, repeat)
    if million_n:
        out += "\n" + million(million_n, repeat)
    return out


def formats(n: int = 100_000, repeat: int = 3) -> str:
    """Write + read ``n`` poses in every format against its reference."""
    rng = np.random.default_rng(0)
    traj = Trajectory(1.4e9 + np.arange(n) * 0.005, Pose(Q.random(n, rng), rng.normal(scale=10, size=(n, 3))))
    folder = Path(tempfile.mkdtemp(prefix="posekit_bench_io_"))
    rows = [
        f"### io: write + read {n:,} poses (median of {repeat})",
        "",
        machine(),
        "",
        "| format | write s | read s | total s | < 1 s | reference | reference s | total / reference |",
        "| --- | ---: | ---: | ---: | :---: | --- | ---: | ---: |",
    ]
    try:
        write_trajectory(folder / "warm.tum", traj[:10])  # numba kernels compiled / loaded outside the timing
        read_trajectory(folder / "warm.tum")
        for fmt, name in FILES.items():
            path = folder / name
            w = _median_time(lambda p=path: write_trajectory(p, traj), repeat)
            r = _median_time(lambda p=path: read_trajectory(p), repeat)
            back = read_trajectory(path)
            assert len(back) == n
            ref_name, ref_s = _reference(fmt, traj, folder, repeat)
            total = w + r
            rows.append(
                f"| {fmt} | {w:.3f} | {r:.3f} | {total:.3f} | {'yes' if total < 1 else 'no'} | {ref_name} | "
                f"{ref_s:.3f} | {total / ref_s:.2f} |"
            )
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    rows += ["", "COLMAP goes through pycolmap.Reconstruction both ways (building the model image by image from Python,"
             " then pycolmap's own text I/O), which alone takes more than a second for 100,000 images."]
    table = "\n".join(rows) + "\n"
    print(table)
    return table


_CONVERT = """
import sys, time
t0 = time.perf_counter()
from posekit.cli import main
try:
    main(["convert", sys.argv[1], "-o", sys.argv[2]])
except SystemExit as e:
    if e.code:
        raise
print(time.perf_counter() - t0)
"""


def _convert_s(src: Path, dst: Path) -> float:
    """Seconds of one ``posekit convert SRC -o DST`` in a fresh interpreter (imports counted, its start not)."""
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", _CONVERT, str(src), str(dst)], capture_output=True, text=True,
                         env=env, check=True)
    return float(out.stdout.split()[-1])


def million(n: int = 1_000_000, repeat: int = 3) -> str:
    """Issue 30's table: ``n`` TUM lines read, written and converted, against numpy in the same run."""
    rng = np.random.default_rng(30)
    traj = Trajectory(1.4e9 + np.arange(n) * 0.005, Pose(Q.random(n, rng), rng.normal(scale=10, size=(n, 3))))
    folder = Path(tempfile.mkdtemp(prefix="posekit_bench_io30_"))
    fmts = ["%.9f"] * 4 + ["%.12f"] * 4  # the TUM writer's
    try:
        src = folder / "in.tum"
        write_trajectory(src, traj)
        write_trajectory(folder / "warm.tum", traj[:10])
        read_trajectory(folder / "warm.tum")
        data = np.loadtxt(src)
        t_load = _median_time(lambda: np.loadtxt(src), repeat)
        t_save = _median_time(lambda: np.savetxt(folder / "ref.txt", data, fmt=fmts), repeat)
        t_read = _median_time(lambda: read_trajectory(src), repeat)
        writes = {ext: _median_time(lambda e=ext: write_trajectory(folder / f"out{e}", traj), repeat)
                  for ext in (".tum", ".csv", ".kitti")}
        _convert_s(folder / "warm.tum", folder / "warm_out.csv")  # kernels cached before the timing
        conv = {ext: sorted(_convert_s(src, folder / f"conv{ext}") for _ in range(repeat))[repeat // 2]
                for ext in (".tum", ".csv")}
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    ref_rw = t_load + t_save
    rows = [
        f"### io: issue 30, {n:,} TUM lines (median of {repeat})",
        "",
        machine(),
        "",
        "| operation | posekit s | numpy reference | numpy s | posekit / numpy | target | met |",
        "| --- | ---: | --- | ---: | ---: | --- | :---: |",
    ]

    def row(op: str, mine: float, ref_name: str, ref: float, target: float, target_text: str) -> None:
        rows.append(f"| {op} | {mine:.3f} | {ref_name} | {ref:.3f} | {mine / ref:.2f} | {target_text} | "
                    f"{'yes' if mine / ref <= target else 'NO'} |")

    row("read_trajectory (TUM)", t_read, "np.loadtxt", t_load, 0.5, "<= 0.5")
    for ext, name in ((".tum", "TUM"), (".csv", "EuRoC"), (".kitti", "KITTI")):
        row(f"write_trajectory ({name})", writes[ext], "np.savetxt (8 cols)", t_save, 0.5, "<= 0.5")
    for ext, name in ((".tum", "TUM"), (".csv", "EuRoC")):
        row(f"`posekit convert` to {name} (fresh interpreter)", conv[ext], "np.loadtxt + np.savetxt", ref_rw,
            0.999999, "< 1")
    table = "\n".join(rows) + "\n"
    print(table)
    return table


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--million", type=int, default=1_000_000, help="lines of the issue-30 table (0: skip it)")
    args = ap.parse_args()
    main(args.n, args.repeat, args.million)
