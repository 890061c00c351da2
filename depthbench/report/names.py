"""How the report names, orders, groups and marks methods, ablations and datasets.

Runs are identified by the names they record (``method``, ``ablation``, ``dataset``, ``setting``);
anything not listed here still appears, after the known names, under its own name. Rows group
runs of identical provenance (:func:`provenance_key`); :func:`oracle_reasons` and
:func:`gt_supervision_reasons` decide a row's marks from the run files alone.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

from depthbench.core.runs import DEFAULT_ABLATION, Run
from depthbench.metrics.protocol import SCALING_LABELS

__all__ = [
    "METHOD_ORDER", "METHOD_LABELS", "DATASET_LABELS", "DATA_ORDER", "ABLATION_ORDER",
    "ABLATION_LOSSES", "ABLATION_MODEL_LABELS", "TEACHER_DEPTH", "STANDARD_SETTINGS", "CUSTOM_SETTING",
    "ORACLE_MARK", "GT_POSES_MARK", "MARK_NOTES",
    "method_label", "data_label", "data_sort_key", "method_sort_key", "ablation_sort_key", "slug",
    "provenance_key", "oracle_reasons", "gt_supervision_reasons", "run_trains", "LADDER_PREFIX",
    "is_ladder", "LADDER_RUNG_ORDER",
]

#: Table I order: the pretrained teacher, the self-supervised baseline, completion, alignment, ours.
METHOD_ORDER = ("teacher-median", "monodepth2", "sparse-completion", "vi-depth-ga", "selftune")
METHOD_LABELS = {
    "teacher-median": "Teacher",
    "monodepth2": "Monodepth2",
    "sparse-completion": "Sparse completion",
    "vi-depth-ga": "VI-Depth GA",
    "selftune": "SelfTune",
}
DATASET_LABELS = {"euroc": "EuRoC", "openloris": "OpenLORIS", "scannet": "ScanNet", "synthetic": "Synthetic"}
#: Row-group order of the tables (the paper's), by data label.
DATA_ORDER = ("EuRoC", "OL-Market", "OL-Home", "OL-Corridor", "OL-Office", "OpenLORIS", "ScanNet", "Synthetic")

#: The ablation that swaps the inverse-depth teacher for a depth-space one (Table III); a
#: ``teacher-median`` run with this ablation is the depth-space teacher itself.
TEACHER_DEPTH = "teacher=depth"

#: Table II order.
ABLATION_ORDER = ("photo-only", "no-lc", DEFAULT_ABLATION, "scratch", "norm-per-image", "no-automask")
#: Which losses each SelfTune ablation uses and whether the student starts from scratch; a run may
#: record its own in its summary (``losses: {photo, d, c}``, ``from_scratch``), which wins.
ABLATION_LOSSES: dict[str, dict[str, bool]] = {
    "photo-only": {"photo": True, "d": False, "c": False, "from_scratch": False},
    "no-lc": {"photo": True, "d": True, "c": False, "from_scratch": False},
    DEFAULT_ABLATION: {"photo": True, "d": True, "c": True, "from_scratch": False},
    "scratch": {"photo": True, "d": True, "c": True, "from_scratch": True},
    "norm-per-image": {"photo": True, "d": True, "c": True, "from_scratch": False},
    "no-automask": {"photo": True, "d": True, "c": True, "from_scratch": False},
    TEACHER_DEPTH: {"photo": True, "d": True, "c": True, "from_scratch": False},
}
#: SelfTune ablations that are rungs of the scale-recovery ladder (``ladder-A`` ...): Table V, not
#: Table II. (The report reads the rung a run records; it never imports the methods.)
LADDER_PREFIX = "ladder-"
#: Table V order of the rungs (a run records its rung in the summary's ``ladder``; ``full`` is
#: rung D with the release teacher).
LADDER_RUNG_ORDER = ("A", "B", "C", "D-oracle0", "D-oracle0.05", "D-oracle0.1", "D-oracle0.2", "D-release")


def is_ladder(ablation: str) -> bool:
    """True for a ladder rung's ablation."""
    return ablation.startswith(LADDER_PREFIX)


ABLATION_MODEL_LABELS = {
    "scratch": "SelfTune*",
    "norm-per-image": "SelfTune (per-image norm.)",
    "no-automask": "SelfTune (no auto-mask)",
    TEACHER_DEPTH: "SelfTune (depth teacher)",
}


def method_label(method: str) -> str:
    return METHOD_LABELS.get(method, method)


#: Split settings that name "the dataset's standard split" rather than an experimental setting: a
#: run with one of these is labelled by its dataset (EuRoC), others by the setting (OL-Market).
STANDARD_SETTINGS = ("paper", "demo", "official", "euroc-paper")
#: The setting a run records when its train / test lists are not a split setting's.
CUSTOM_SETTING = "custom"


def data_label(run: Run) -> str:
    """The Data column of a run: its setting (``OL-Market``), its dataset's display name, or
    ``EuRoC (custom split)``."""
    name = DATASET_LABELS.get(run.dataset, run.dataset)
    if run.setting == CUSTOM_SETTING:
        return f"{name} (custom split)"
    if run.setting and run.setting not in STANDARD_SETTINGS:
        return run.setting
    return name


def data_sort_key(label: str) -> tuple[int, str]:
    return (DATA_ORDER.index(label) if label in DATA_ORDER else len(DATA_ORDER), label)


def method_sort_key(method: str) -> tuple[int, str]:
    return (METHOD_ORDER.index(method) if method in METHOD_ORDER else len(METHOD_ORDER), method)


def ablation_sort_key(ablation: str) -> tuple[int, str]:
    return (ABLATION_ORDER.index(ablation) if ablation in ABLATION_ORDER else len(ABLATION_ORDER), ablation)


def slug(text: str) -> str:
    """A file-name-safe form of a label."""
    out = "".join(c if c.isalnum() or c in "-_." else "-" for c in text)
    return out.strip("-").lower() or "x"


# --------------------------------------------------------------------------------------------
# provenance and marks
# --------------------------------------------------------------------------------------------
#: Config keys that do not change what a run measures (where the data live, the seed that
#: distinguishes the runs of one row, data-loading processes).
_NEUTRAL_CONFIG_KEYS = (("method",), ("preset",), ("data", "root"), ("loop", "seed"), ("loop", "num_workers"))

#: A row that uses ground truth a deployed method would not have: never bold.
ORACLE_MARK = "†"
#: A row trained on GT poses because the data offer no other metric poses (ScanNet, as the paper).
GT_POSES_MARK = "‡"
MARK_NOTES = {
    ORACLE_MARK: "oracle, uses ground truth a deployed method would not have (never bold)",
    GT_POSES_MARK: "trained on GT poses: the data have no VIO poses (the paper's protocol)",
}


def _config_digest(config: dict | None) -> str | None:
    if not isinstance(config, dict):
        return None
    data = json.loads(json.dumps(config, sort_keys=True, default=str))
    for path in _NEUTRAL_CONFIG_KEYS:
        node = data
        for key in path[:-1]:
            node = node.get(key) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(path[-1], None)
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:12]


def _names(value: Any) -> tuple[str, ...]:
    return tuple(str(v) for v in value) if isinstance(value, list) else ()


def provenance_key(run: Run) -> tuple:
    """What must be equal for runs to share a row: method, ablation, preset, dataset, setting,
    train / test sequences, pose and sparse source, and the config apart from the seed and the
    data root (``--set`` overrides make another experiment)."""
    s = run.summary
    return (run.method, run.ablation, s.get("preset"), run.dataset, run.setting, _names(s.get("train")),
            _names(s.get("test")), s.get("pose_source") if run_trains(run) else None, s.get("sparse_source"),
            _config_digest(run.config))


def run_trains(run: Run) -> bool:
    """Whether the run trained a model (recorded as ``trains``; older runs: they have a seed)."""
    s = run.summary
    return bool(s["trains"]) if isinstance(s.get("trains"), bool) else s.get("seed") is not None


def _oracle_networks(node: Any, where: str = "") -> list[str]:
    out = []
    if isinstance(node, dict):
        net = node.get("network")
        if isinstance(net, str) and net.startswith("oracle"):
            out.append(f"{where + '.' if where else ''}network={net}")
        for key, value in node.items():
            out += _oracle_networks(value, f"{where}.{key}" if where else key)
    return out


def _trained_on_gt(run: Run) -> bool:
    return run_trains(run) and run.summary.get("pose_source") == "gt"


def _alternative_poses(run: Run) -> list[str]:
    return [p for p in _names(run.summary.get("metric_pose_sources")) if p != "gt"]


def oracle_reasons(run: Run) -> list[str]:
    """Why a run is an oracle (empty if it is not): an oracle network in its config; a primary
    scaling aligned with GT (GT median, least squares); training on GT poses where the data offer a
    non-GT metric source; a sparse source sampled from GT depth."""
    s = run.summary
    reasons = [f"oracle network ({n})" for n in _oracle_networks(run.config)]
    if run.primary_scaling != "none":
        reasons.append(f"{SCALING_LABELS.get(run.primary_scaling, run.primary_scaling)} scaling")
    if _trained_on_gt(run) and _alternative_poses(run):
        reasons.append(f"trained on GT poses ({', '.join(_alternative_poses(run))} available)")
    sparse = s.get("sparse_source")
    if isinstance(sparse, str) and sparse:
        gt = s.get("sparse_gt_derived")
        if (bool(gt) if isinstance(gt, bool) else sparse.startswith("gt-sample")):
            reasons.append(f"sparse depth sampled from GT ({sparse})")
    return reasons


def gt_supervision_reasons(run: Run) -> list[str]:
    """GT used as training supervision where the data have nothing else (marked, may be bold):
    GT poses when no non-GT metric pose source exists."""
    if _trained_on_gt(run) and not _alternative_poses(run):
        return ["trained on GT poses (no VIO poses in the data)"]
    return []
