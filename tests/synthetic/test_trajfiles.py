"""VINS-Mono and TUM trajectory files: exact layout, parsed back with plain readers."""

from __future__ import annotations

import numpy as np

from depthbench.geometry.rotations import quat_wxyz_to_matrix, quat_xyzw_to_matrix
from depthbench.synthetic.trajfiles import TUM_HEADER, write_tum, write_vins_result


def test_vins_result_layout_and_values(tmp_path, mav_seq):
    path = tmp_path / "vins_result_no_loop.csv"
    T = mav_seq.T_world_body_vio
    write_vins_result(path, mav_seq.t_ns, T, mav_seq.velocity_world_vio)
    lines = path.read_text().splitlines()
    assert len(lines) == mav_seq.num_frames
    fields = lines[0].split(",")
    assert len(fields) == 12 and fields[-1] == ""  # 11 values and the trailing comma
    rows = np.array([[float(x) for x in ln.split(",")[:-1]] for ln in lines])
    assert np.all(np.abs(rows[:, 0] - mav_seq.t_ns) < 1000)  # printed from a double: last digits approximate
    np.testing.assert_allclose(rows[:, 1:4], T[:, :3, 3], atol=1e-6)
    np.testing.assert_allclose(quat_wxyz_to_matrix(rows[:, 4:8]), T[:, :3, :3], atol=1e-5)
    np.testing.assert_allclose(rows[:, 8:11], mav_seq.velocity_world_vio, atol=1e-6)


def test_tum_layout_and_values(tmp_path, wheeled_seq):
    path = tmp_path / "traj.txt"
    write_tum(path, wheeled_seq.t_ns, wheeled_seq.T_world_body_vio, comment="vio-sim")
    lines = path.read_text().splitlines()
    assert lines[0] == TUM_HEADER and lines[1] == "# vio-sim"
    data = [ln.split() for ln in lines if not ln.startswith("#")]
    assert all(len(r) == 8 for r in data)
    # exact nanoseconds survive as decimal seconds
    assert [int(r[0].replace(".", "")) for r in data] == wheeled_seq.t_ns.tolist()
    vals = np.array([[float(x) for x in r[1:]] for r in data])
    np.testing.assert_allclose(vals[:, :3], wheeled_seq.T_world_body_vio[:, :3, 3], atol=1e-6)
    np.testing.assert_allclose(quat_xyzw_to_matrix(vals[:, 3:]), wheeled_seq.T_world_body_vio[:, :3, :3], atol=1e-5)
