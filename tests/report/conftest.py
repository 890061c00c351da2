"""Hand-made run directories for the report tests."""

from __future__ import annotations

import numpy as np
import pytest

from depthbench.core.runs import RunWriter
from depthbench.metrics import EIGEN_METRICS, EvalProtocol


def make_evaluation(scaling: str, values: dict[str, float], *, n_frames: int = 10, ratio=None) -> dict:
    """An evaluation summary as the metrics engine writes it, with chosen means."""
    metrics = {k: {"mean": float(values[k]), "ci95": [float(values[k]) - 0.01, float(values[k]) + 0.01]}
               for k in EIGEN_METRICS}
    scale = None if ratio is None else {"kind": "per-frame", "mean": ratio[0], "std": ratio[1],
                                        "median": ratio[0], "std_rel": ratio[1] / ratio[0]}
    return {"scaling": scaling, "protocol": EvalProtocol(scaling=scaling).to_dict(), "n_frames": n_frames,
            "n_frames_without_gt": 0, "metrics": metrics, "scale": scale}


def metric_values(base: float) -> dict[str, float]:
    """Seven distinct, plausible numbers derived from ``base`` (lower errors for lower base)."""
    return {"abs_rel": base, "sq_rel": base / 2, "rmse": 4 * base, "rmse_log": base * 1.1,
            "a1": 1 - base, "a2": 1 - base / 2, "a3": 1 - base / 4}


# (method, ablation, dataset, setting, primary scaling, base of the primary numbers)
RUNS = [
    ("teacher-median", "full", "euroc", None, "median", 0.30),
    ("monodepth2", "full", "euroc", None, "none", 0.25),
    ("selftune", "full", "euroc", None, "none", 0.1234567),
    ("selftune", "photo-only", "euroc", None, "none", 0.20),
    ("selftune", "no-lc", "euroc", None, "none", 0.15),
    ("selftune", "scratch", "euroc", None, "none", 0.17),
    ("teacher-median", "full", "openloris", "OL-Market", "median", 0.40),
    ("selftune", "full", "openloris", "OL-Market", "none", 0.2000004),
    ("vi-depth-ga", "full", "openloris", "OL-Market", "none", 0.2000001),  # ties at 3 decimals
    ("teacher-median", "teacher=depth", "openloris", "OL-Market", "median", 0.35),
    ("selftune", "teacher=depth", "openloris", "OL-Market", "none", 0.27),
]


def write_runs(root, *, with_figures: bool = True):
    rng = np.random.default_rng(0)
    h, w = 12, 16
    for k, (method, ablation, dataset, setting, primary, base) in enumerate(RUNS):
        run_dir = root / f"{k:02d}_{method}_{ablation}_{setting or dataset}"
        with RunWriter(run_dir) as wr:
            wr.write_config({"method": method, "ablation": ablation, "lr": 1e-4})
            evals = {primary: make_evaluation(primary, metric_values(base), ratio=None if primary == "none"
                                              else (0.8, 0.1))}
            other = "median" if primary == "none" else "none"
            evals[other] = make_evaluation(other, metric_values(base * (0.9 if other == "median" else 1.5)),
                                           ratio=(1.2 + k / 100, 0.05) if other == "median" else None)
            if with_figures:
                gt = rng.uniform(0.5, 5, (h, w)).astype(np.float32)
                gt[0, :4] = 0
                for frame in (3, 7):
                    wr.write_samples(frame, image=rng.integers(0, 255, (h, w, 3), dtype=np.uint8), gt_m=gt,
                                     pred_m=gt * (1 + base), sequence="test-seq", scaling=primary)
                wr.write_bins([{"scaling": primary, "lo_m": float(b), "hi_m": float(b + 1), "n_pixels": 10 * (b + 1),
                                "abs_rel": base * (1 + b / 4), "sq_rel": base, "rmse": base * b, "a1": 1 - base}
                               for b in range(4)])
                if method == "selftune":
                    for step in range(0, 50, 10):
                        wr.append_curve(step, photo=0.2 - step / 1000 - base / 10, distill=0.05 / (1 + step) + base)
                if method == "selftune" and ablation == "full":
                    depth = np.stack([gt * (1 + base)] * 3)
                    T = np.stack([np.eye(4)] * 3)
                    T[:, 0, 3] = [0.0, 0.1, 0.2]
                    K = np.array([[20.0, 0, 7.5], [0, 20.0, 5.5], [0, 0, 1]])
                    wr.write_point_cloud_source(depth, T, K, image=rng.integers(0, 255, (3, h, w, 3), dtype=np.uint8))
            wr.write_summary(method=method, dataset=dataset, ablation=ablation, setting=setting, seed=0,
                             primary_scaling=primary, evaluations=evals)
    (root / "zz_unfinished").mkdir()
    (root / "zz_unfinished" / "config.yaml").write_text("a: 1\n")
    return root


@pytest.fixture(scope="session")
def runs_root(tmp_path_factory):
    return write_runs(tmp_path_factory.mktemp("runs"))
