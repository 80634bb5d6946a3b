"""A format added in one module with one registration shows up in detection, the API, the CLI and convert."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from posekit import quat as Q
from posekit.errors import PosekitError
from posekit.io import FORMATS, Format, detect_format, read_trajectory, register_format, write_trajectory
from posekit.pose import Pose
from posekit.trajectory import Trajectory

# the whole toy format: one module, one registration. A line is "t x y z rx ry rz" (rotation vector).
TOY_MODULE = '''
import numpy as np
from posekit import quat as Q
from posekit.io import Format, register_format
from posekit.io._common import at_lines, atomic_write_text, data_lines, parse_numeric_rows, read_text
from posekit.io._common import stamped_trajectory

def read_toy(path, duplicates="first", sort=False):
    lines = data_lines(read_text(path))
    arr = parse_numeric_rows(lines, path, 7, "t x y z rx ry rz")
    where = at_lines(path, np.array([n for n, _ in lines]))
    return stamped_trajectory(arr[:, 0], Q.from_rotvec(arr[:, 4:7]), arr[:, 1:4], path, where, duplicates, sort)

def write_toy(path, trajectory):
    rows = np.column_stack([trajectory.timestamps, trajectory.positions, Q.to_rotvec(trajectory.quats)])
    atomic_write_text(path, "".join(" ".join(f"{v:.17g}" for v in r) + "\\n" for r in rows))

register_format(Format(name="toy", description="toy: t x y z rx ry rz (rotation vector), world_from_cam",
                       suffixes=(".toy",), reader=read_toy, writer=write_toy))
'''


@pytest.fixture
def toy(tmp_path, monkeypatch):
    (tmp_path / "toyformat.py").write_text(TOY_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    module = importlib.import_module("toyformat")
    yield module
    FORMATS.pop("toy", None)
    sys.modules.pop("toyformat", None)


def _traj(n=6, seed=0):
    rng = np.random.default_rng(seed)
    return Trajectory(np.arange(n) * 0.1, Pose(Q.random(n, rng), rng.normal(size=(n, 3))))


def test_toy_format_by_suffix_and_in_the_api(toy, tmp_path):
    assert "toy" in FORMATS and detect_format(tmp_path / "a.toy", for_writing=True) == "toy"
    traj = _traj()
    write_trajectory(tmp_path / "a.toy", traj)
    back = read_trajectory(tmp_path / "a.toy")
    np.testing.assert_allclose(back.positions, traj.positions, atol=1e-15)
    assert Q.angle_between(back.quats, traj.quats).max() < 1e-12
    with pytest.raises(PosekitError, match="format 'toy' takes no option 'times'"):
        read_trajectory(tmp_path / "a.toy", times="t.txt")
    with pytest.raises(PosekitError, match="already registered"):
        register_format(Format(name="toy", description="again", reader=toy.read_toy))
    with pytest.raises(PosekitError, match=r"suffix '\.tum' already means format 'tum'"):
        register_format(Format(name="toy2", description="clash", reader=toy.read_toy, suffixes=(".tum",)))


def test_toy_format_in_the_cli_choices_and_convert(toy, tmp_path):
    # a fresh process that imports the toy module first, as a plug-in would be imported
    src = tmp_path / "in.tum"
    write_trajectory(src, _traj(seed=1))
    code = textwrap.dedent(f"""
        import sys; sys.path.insert(0, {str(tmp_path)!r}); import toyformat
        from posekit.cli import main
        sys.argv = ["posekit"] + sys.argv[1:]
        main()
    """)
    help_text = subprocess.run([sys.executable, "-c", code, "convert", "--help"], capture_output=True, text=True)
    assert help_text.returncode == 0, help_text.stderr
    assert "toy" in help_text.stdout.split("--from [")[1].split("]")[0].split("|")
    assert "toy: t x y z rx ry rz" in help_text.stdout
    done = subprocess.run([sys.executable, "-c", code, "convert", str(src), str(tmp_path / "out.toy")],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    back = read_trajectory(tmp_path / "out.toy")
    np.testing.assert_allclose(back.positions, read_trajectory(src).positions, atol=1e-9)
