"""Which sequences a method trains and tests on, and with which poses: shared by every method.

A :class:`DataConfig` names a data root and a dataset; the train / test sequences come from the
dataset's versioned split files (``depthbench/datasets/splits``); ``data.train`` / ``data.test``
replace their part. A split that is not exactly a setting's files is the setting ``custom``
(:func:`split_of`), so a run tested on its training sequence never passes for a paper-split run.
Sequences listed for training but not converted under the root are skipped and reported (users
often convert a subset); every test sequence must exist.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from depthbench.core.errors import ConfigError, InputError
from depthbench.datasets.format import Sequence, sequence_path
from depthbench.datasets.splits import load_split

__all__ = ["DataConfig", "ResolvedData", "resolve_data", "split_of", "run_setting", "DEFAULT_SETTINGS",
           "VIO_SOURCE_PREFERENCE", "CUSTOM_SETTING", "SPARSE_SOURCE_PREFERENCE", "NO_SPARSE_HINT"]

#: The split setting used when ``setting`` is empty.
DEFAULT_SETTINGS = {"euroc": "paper", "openloris": "OL-Office", "scannet": "demo", "synthetic": "euroc-paper"}

#: Pose sources tried, in order, when ``pose_source`` is "auto": the metric VIO a user imported or
#: the simulated one; never ground truth unless asked for.
VIO_SOURCE_PREFERENCE = ("vio-sim", "vins", "vio", "imported", "odom")

#: The setting of a split that is not exactly one of the dataset's split settings.
CUSTOM_SETTING = "custom"

#: What a method that needs sparse depth says when the data have none.
NO_SPARSE_HINT = ("import SLAM points with 'depthbench sparse add FILE.h5 SOURCE:NAME' or 'prepare --sparse "
                  "SOURCE:NAME' (VINS bag topics, CSV, PLY, COLMAP; docs/datasets.md)")

#: Sparse sources tried, in order, when ``sparse_source`` is "auto": the simulated or imported SLAM
#: points first, points sampled from ground truth (ScanNet's protocol) last.
SPARSE_SOURCE_PREFERENCE = ("vio-sim", "vins", "vio", "imported", "colmap", "gt-sample-100")


@dataclass(frozen=True)
class DataConfig:
    """The data of a run.

    Attributes:
        root: data root holding ``<dataset>/<sequence>.h5``.
        dataset: dataset name (the folder under ``root``).
        setting: split setting (``""`` = the dataset's default, see :data:`DEFAULT_SETTINGS`), a
            folder of ``depthbench/datasets/splits/<dataset>/``.
        train, test: sequence names replacing the setting's train / test part
            (``--set data.train=V1_01_easy,V1_02_medium``); a split that then differs from the
            setting's files is recorded as the setting ``custom``.
        pose_source: poses for self-supervision: "auto" (the dataset's VIO source), "gt", or a name.
        sparse_source: sparse depth source for methods that use one ("auto" = the first that
            exists of :data:`SPARSE_SOURCE_PREFERENCE`: SLAM points before GT-derived ones).
        size: (height, width) the method works at (images resized on load), or () for the stored size.
        eval_stride: evaluate every N-th test frame.
        max_train_frames: cap on training snippets (0 = all), for quick presets.
        frame_step: source frames of a training snippet are t − k and t + k with k = frame_step
            (1 = adjacent frames, as the paper). At low working resolution the parallax between
            adjacent frames is sub-pixel and carries almost no scale signal; a larger k restores it.
    """

    root: str = "data"
    dataset: str = "euroc"
    setting: str = ""
    train: tuple[str, ...] = ()
    test: tuple[str, ...] = ()
    pose_source: str = "auto"
    sparse_source: str = "auto"
    size: tuple[int, ...] = ()
    eval_stride: int = 1
    max_train_frames: int = 0
    frame_step: int = 1

    def __post_init__(self):
        if self.size and (len(self.size) != 2 or min(self.size) <= 0):
            raise ValueError(f"data.size must be [height, width], got {list(self.size)}")
        if self.eval_stride < 1:
            raise ValueError(f"data.eval_stride must be >= 1, got {self.eval_stride}")
        if self.frame_step < 1:
            raise ValueError(f"data.frame_step must be >= 1, got {self.frame_step}")

    @property
    def resize(self) -> tuple[int, int] | None:
        return (int(self.size[0]), int(self.size[1])) if self.size else None


@dataclass
class ResolvedData:
    """Sequences found for a :class:`DataConfig`.

    Attributes:
        setting: the split setting, :data:`CUSTOM_SETTING` when the lists are not a setting's.
        train, test: the sequence files used.
        skipped: training sequences of the split that are not converted.
        pose_source: the poses trained on (None for methods that use none).
        sparse_source: the sparse depth source (None if the files have none).
        metric_pose_sources: the non-GT metric pose sources the files offer (e.g. ``vins``): where
            there is one, training on ``gt`` is an oracle.
    """

    setting: str
    train: list[Path]
    test: list[Path]
    skipped: list[str]
    pose_source: str | None
    sparse_source: str | None
    metric_pose_sources: list[str] = field(default_factory=list)

    def describe(self) -> str:
        skipped = f"; not converted, skipped: {', '.join(self.skipped)}" if self.skipped else ""
        return (f"train {', '.join(p.stem for p in self.train)}; test {', '.join(p.stem for p in self.test)}; "
                f"poses {self.pose_source or 'none'}{skipped}")


def split_of(cfg: DataConfig) -> tuple[str, dict[str, list[str]]]:
    """The setting and the ``{"train", "test"}`` sequence names of ``cfg`` (no file is opened).

    The setting's split files give both parts; ``data.train`` / ``data.test`` replace theirs. The
    setting is :data:`CUSTOM_SETTING` when the result differs from the setting's files (or when
    the dataset has no split files and the lists are given).
    """
    setting = cfg.setting or DEFAULT_SETTINGS.get(cfg.dataset, "")
    base = None
    if setting:
        files = load_split(cfg.dataset, setting)
        base = {"train": list(files["train"]), "test": list(files["test"])}
    elif not (cfg.train or cfg.test):
        raise ConfigError(f"no split for dataset {cfg.dataset!r}: give data.setting or data.train / data.test")
    split = {part: list(getattr(cfg, part)) if getattr(cfg, part) else list((base or {}).get(part, []))
             for part in ("train", "test")}
    return (setting if base is not None and split == base else CUSTOM_SETTING), split


def run_setting(cfg: DataConfig) -> str | None:
    """The setting part of a default run id: the setting when named explicitly, ``custom-<hash>``
    (of the sequence lists) for a custom split, None for the dataset's default setting."""
    setting, split = split_of(cfg)
    if setting == CUSTOM_SETTING:
        digest = hashlib.sha256(repr((split["train"], split["test"])).encode()).hexdigest()[:6]
        return f"{CUSTOM_SETTING}-{digest}"
    return cfg.setting or None


def _pick(kind: str, requested: str, available: list[str], preference: tuple[str, ...], path: Path) -> str | None:
    if requested != "auto":
        if requested not in available:
            raise InputError(path, f"has no {kind} source {requested!r}; available: {', '.join(available) or 'none'}")
        return requested
    for name in preference:
        if name in available:
            return name
    return None


def resolve_data(cfg: DataConfig, *, need_train: bool = True, need_poses: bool = True,
                 sparse_preference: tuple[str, ...] = SPARSE_SOURCE_PREFERENCE) -> ResolvedData:
    """Find the train / test files of ``cfg`` and choose its pose and sparse sources."""
    setting, split = split_of(cfg)
    shown = setting if setting != CUSTOM_SETTING else f"{CUSTOM_SETTING} split"
    root = Path(cfg.root)
    train, skipped = [], []
    for name in split["train"]:
        p = sequence_path(root, cfg.dataset, name)
        (train if p.exists() else skipped).append(p if p.exists() else name)
    test = []
    for name in split["test"]:
        p = sequence_path(root, cfg.dataset, name)
        if not p.exists():
            raise InputError(p, f"test sequence {name} of {cfg.dataset}/{shown} is not converted "
                                f"(run 'depthbench prepare {cfg.dataset}')")
        test.append(p)
    if not test:
        raise ConfigError(f"{cfg.dataset}/{shown}: no test sequence")
    if need_train and not train:
        raise InputError(root / cfg.dataset, f"no training sequence of {cfg.dataset}/{shown} is converted "
                                             f"(expected {', '.join(split['train']) or 'a data.train list'})")
    probe = Sequence(train[0] if train else test[0])
    metric = [n for n in probe.pose_sources if n != "gt" and probe.pose_info(n)["metric"]]
    pose = None
    if need_poses:
        pose = _pick("pose", cfg.pose_source, probe.pose_sources, VIO_SOURCE_PREFERENCE, probe.path)
        if pose is None:
            raise InputError(probe.path, "no VIO pose source (add one with 'depthbench poses add FILE.h5 TRAJ:vins', "
                                         "or use data.pose_source=gt)")
        for p in train:
            if pose not in Sequence(p).pose_sources:
                raise InputError(p, f"has no pose source {pose!r}")
    sparse = None
    if probe.sparse_sources:
        sparse = _pick("sparse", cfg.sparse_source, probe.sparse_sources, sparse_preference, probe.path)
    return ResolvedData(setting, train, test, [str(s) for s in skipped], pose, sparse, metric)


def training_set(data: ResolvedData, cfg: DataConfig, *, with_sparse: bool = False, with_depth: bool = False,
                 cache_mb: float = 0):
    """The snippets every self-supervised method trains on: frames (t − k, t, t + k) with
    k = ``cfg.frame_step`` of the train sequences at ``cfg.size``, with the chosen pose source
    (and sparse source), capped to ``cfg.max_train_frames`` snippets spread evenly over the set.
    ``with_depth`` adds the target's GT depth (``"depth_m"``): for oracle networks only, never a
    training loss. ``cache_mb``: frames kept in memory (``loop.cache_mb``; see
    :class:`~depthbench.datasets.loader.SnippetDataset`)."""
    offsets = (-cfg.frame_step, 0, cfg.frame_step)
    import numpy as np

    from depthbench.datasets.loader import SnippetDataset

    ds = SnippetDataset(data.train, offsets=offsets, pose_source=data.pose_source,
                        sparse_source=data.sparse_source if with_sparse else None, size=cfg.resize,
                        with_depth=with_depth, cache_mb=cache_mb)
    if cfg.max_train_frames and len(ds) > cfg.max_train_frames:
        ds.items = ds.items[np.linspace(0, len(ds) - 1, cfg.max_train_frames).round().astype(int)]
    return ds
