"""Writes the nerfstudio / instant-ngp fixtures of tests/test_issue29_formats.py (numpy only, seed 29).

Four cameras of a COLMAP-like model (world_from_cam, OpenCV camera, COLMAP's world) are written to
``nerf_fixture_truth.tum`` and converted the way the two tools convert a COLMAP model:

* ``ns-process-data_transforms.json``: nerfstudio's ``colmap_to_json`` (nerfstudio/process_data/colmap_utils.py):
  ``c2w = inv(w2c); c2w[0:3, 1:3] *= -1; c2w = c2w[[0, 2, 1, 3], :]; c2w[2, :] *= -1``, frames in COLMAP image-id
  order with ``colmap_im_id``, the OPENCV camera's ``w h fl_x fl_y cx cy k1 k2 p1 p2`` at the top level, and
  ``applied_transform = eye(4)[:3][[0, 2, 1]]`` with its third row negated, ``ply_file_path``;
* ``colmap2nerf_transforms.json``: instant-ngp's scripts/colmap2nerf.py: ``c2w[0:3, 2] *= -1; c2w[0:3, 1] *= -1;
  c2w = c2w[[1, 0, 2, 3], :]; c2w[2, :] *= -1``, then the scene rotated so the mean camera up is +z, moved so the
  cameras' centre of attention is the origin and scaled so the mean camera distance is 4 (none of it recorded in
  the file), ``camera_angle_x/y``, ``fl_x ... h``, ``k1 k2 k3 k4 p1 p2``, ``is_fisheye``, ``aabb_scale``, frames
  with ``file_path`` ``./images/NNNN.jpg``, ``sharpness`` and ``transform_matrix``.

Run from the repository root: ``python tests/data/make_nerf_fixtures.py``.
"""

import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def quat_to_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def rotmat(a, b):  # colmap2nerf's rotation taking a onto b
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = np.dot(a, b)
    s = np.linalg.norm(v)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k * ((1 - c) / (s ** 2 + 1e-10))


def closest_point_2_lines(oa, da, ob, db):
    da, db = da / np.linalg.norm(da), db / np.linalg.norm(db)
    c = np.cross(da, db)
    denom = np.linalg.norm(c) ** 2
    t = ob - oa
    ta = np.linalg.det([t, db, c]) / (denom + 1e-10)
    tb = np.linalg.det([t, da, c]) / (denom + 1e-10)
    if ta > 0:
        ta = 0
    if tb > 0:
        tb = 0
    return (oa + ta * da + ob + tb * db) * 0.5, denom


def main():
    rng = np.random.default_rng(29)
    # cameras on an arc around a point, looking at it (OpenCV camera), with some roll noise; COLMAP's y is down
    target = np.array([0.2, 0.5, 4.0])
    poses = []
    for k in range(4):
        a = -0.6 + 0.4 * k
        c = target + 3.0 * np.array([np.sin(a), -0.3, -np.cos(a)]) + rng.normal(0, 0.05, 3)
        z = (target - c) / np.linalg.norm(target - c)
        x = np.cross(np.array([0.0, 1.0, 0.0]), z)  # y down: right = down x forward
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        r = np.stack([x, y, z], axis=1)
        small = rng.normal(0, 0.03, 3)
        kx = np.array([[0, -small[2], small[1]], [small[2], 0, -small[0]], [-small[1], small[0], 0]])
        u, _, vt = np.linalg.svd(r @ (np.eye(3) + kx))
        poses.append((u @ vt, c))
    with open(HERE / "nerf_fixture_truth.tum", "w") as fh:
        fh.write("# world_from_cam (OpenCV camera) in the COLMAP world of the nerf fixtures; "
                 "make_nerf_fixtures.py, seed 29\n# timestamp tx ty tz qx qy qz qw\n")
        for i, (r, c) in enumerate(poses):
            w = np.sqrt(max(1e-12, 1 + np.trace(r))) / 2
            q = np.array([w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w),
                          (r[1, 0] - r[0, 1]) / (4 * w)])
            assert np.allclose(quat_to_matrix(q), r, atol=1e-12)
            fh.write(f"{i:.1f} {c[0]:.17g} {c[1]:.17g} {c[2]:.17g} {q[1]:.17g} {q[2]:.17g} {q[3]:.17g} {q[0]:.17g}\n")
    w2c = []
    for r, c in poses:
        m = np.eye(4)
        m[:3, :3] = r.T
        m[:3, 3] = -r.T @ c
        w2c.append(m)

    # --- nerfstudio ns-process-data (colmap_to_json); image ids 2, 1, 3, 4 hold frames 1, 0, 2, 3
    frames = []
    for im_id, k in ((1, 1), (2, 0), (3, 2), (4, 3)):
        c2w = np.linalg.inv(w2c[k])
        c2w[0:3, 1:3] *= -1
        c2w = c2w[np.array([0, 2, 1, 3]), :]
        c2w[2, :] *= -1
        frames.append({"file_path": f"images/frame_{k + 1:05d}.png", "transform_matrix": c2w.tolist(),
                       "colmap_im_id": im_id})
    out = {"w": 640, "h": 480, "fl_x": 520.5, "fl_y": 519.25, "cx": 320.25, "cy": 240.75, "k1": -0.01, "k2": 0.002,
           "p1": 0.0001, "p2": -0.0002, "camera_model": "OPENCV", "frames": frames}
    applied = np.eye(4)[:3, :]
    applied = applied[np.array([0, 2, 1]), :]
    applied[2, :] *= -1
    out["applied_transform"] = applied.tolist()
    out["ply_file_path"] = "sparse_pc.ply"
    with open(HERE / "ns-process-data_transforms.json", "w", encoding="utf-8") as f:
        json.dump(out, f, indent=4)

    # --- instant-ngp colmap2nerf.py
    w, h, fl_x, fl_y, cx, cy = 640, 480, 520.5, 519.25, 320.25, 240.75
    angle_x = np.arctan(w / (fl_x * 2)) * 2
    angle_y = np.arctan(h / (fl_y * 2)) * 2
    out = {"camera_angle_x": angle_x, "camera_angle_y": angle_y, "fl_x": fl_x, "fl_y": fl_y, "k1": -0.01,
           "k2": 0.002, "k3": 0, "k4": 0, "p1": 0.0001, "p2": -0.0002, "is_fisheye": False, "cx": cx, "cy": cy,
           "w": w, "h": h, "aabb_scale": 16, "frames": []}
    up = np.zeros(3)
    for k in range(4):
        c2w = np.linalg.inv(w2c[k])
        c2w[0:3, 2] *= -1
        c2w[0:3, 1] *= -1
        c2w = c2w[[1, 0, 2, 3], :]
        c2w[2, :] *= -1
        up += c2w[0:3, 1]
        out["frames"].append({"file_path": f"./images/{k + 1:04d}.jpg", "sharpness": 50.0 + k,
                              "transform_matrix": c2w})
    up = up / np.linalg.norm(up)
    r = np.pad(rotmat(up, [0, 0, 1]), [0, 1])
    r[-1, -1] = 1
    for f in out["frames"]:
        f["transform_matrix"] = np.matmul(r, f["transform_matrix"])
    totw, totp = 0.0, np.zeros(3)
    for f in out["frames"]:
        mf = f["transform_matrix"][0:3, :]
        for g in out["frames"]:
            mg = g["transform_matrix"][0:3, :]
            p, wt = closest_point_2_lines(mf[:, 3], mf[:, 2], mg[:, 3], mg[:, 2])
            if wt > 0.00001:
                totp += p * wt
                totw += wt
    totp /= totw
    for f in out["frames"]:
        f["transform_matrix"][0:3, 3] -= totp
    avglen = np.mean([np.linalg.norm(f["transform_matrix"][0:3, 3]) for f in out["frames"]])
    for f in out["frames"]:
        f["transform_matrix"][0:3, 3] *= 4.0 / avglen
        f["transform_matrix"] = f["transform_matrix"].tolist()
    with open(HERE / "colmap2nerf_transforms.json", "w") as outfile:
        json.dump(out, outfile, indent=2)


if __name__ == "__main__":
    main()
