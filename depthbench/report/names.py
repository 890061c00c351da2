"""How the report names, orders and groups methods, ablations and datasets.

Runs are identified by the names they record (``method``, ``ablation``, ``dataset``, ``setting``);
anything not listed here still appears, after the known names, under its own name.
"""

from __future__ import annotations

from depthbench.core.runs import DEFAULT_ABLATION, Run

__all__ = [
    "METHOD_ORDER", "METHOD_LABELS", "DATASET_LABELS", "DATA_ORDER", "ABLATION_ORDER",
    "ABLATION_LOSSES", "ABLATION_MODEL_LABELS", "TEACHER_DEPTH", "STANDARD_SETTINGS",
    "method_label", "data_label", "data_sort_key", "method_sort_key", "ablation_sort_key", "slug",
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


def data_label(run: Run) -> str:
    """The Data column of a run: its setting (``OL-Market``) or its dataset's display name."""
    if run.setting and run.setting not in STANDARD_SETTINGS:
        return run.setting
    return DATASET_LABELS.get(run.dataset, run.dataset)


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
