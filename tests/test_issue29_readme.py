"""Issue 29: the README's "Camera paths for rendering" command lines run as written (its Python block runs in
tests/test_readme.py with every other block)."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pygltflib

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")


def test_camera_path_section_commands_run(tmp_path):
    section = re.search(r"## Camera paths for rendering\n(.*?)\n## ", README, re.S)
    assert section, "the README has no 'Camera paths for rendering' section"
    text = section.group(1)
    assert "```python" in text and "orbit(" in text and ".glb" in text and "plot_camera_path" in text
    lines = [ln for b in re.findall(r"```bash\n(.*?)```", text, re.S) for ln in b.splitlines() if ln.strip()]
    assert len(lines) >= 4
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "data").symlink_to(ROOT / "tests" / "data")
    for line in lines:
        argv = shlex.split(line, comments=True)
        assert argv[0] == "posekit", line
        done = subprocess.run([sys.executable, "-m", "posekit", *argv[1:]], capture_output=True, text=True,
                              cwd=tmp_path, timeout=300, env=dict(os.environ, PYTHONPATH=str(ROOT)))
        assert done.returncode == 0, f"{line}\n{done.stderr[-2000:]}"
    cams = json.loads((tmp_path / "camera_path.json").read_text())
    assert len(cams["camera_path"]) == 240 and cams["render_width"] == 1280
    assert len(json.loads((tmp_path / "orbit.json").read_text())["camera_path"]) == 240
    g = pygltflib.GLTF2().load(str(tmp_path / "blender.glb"))
    assert len(g.cameras) == 1 and len(g.animations) == 1
    assert (tmp_path / "path.png").stat().st_size > 10_000 and "Plotly" in (tmp_path / "path.html").read_text()
    assert json.loads((tmp_path / "transforms.json").read_text())["fl_x"] == 517.3
    assert json.loads((tmp_path / "smooth_path.json").read_text())["fps"] == 30.0
