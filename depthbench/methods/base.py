"""The method contract (:class:`Method`), how ``depthbench run`` builds a config, and the run skeleton.

A method is a subclass of :class:`Method` registered in :data:`depthbench.methods.registry.METHODS`:

- ``name`` and ``config_class`` (a frozen dataclass; its fields are the single home of the
  defaults), presets in ``depthbench/methods/presets/<name>/<preset>.yaml``;
- ``ablations``: name -> list of ``key=value`` overrides (``full`` = none);
- ``trains`` (it fits a model), ``uses_sparse`` (it reads a sparse depth source),
  ``predicts_depth`` (``depthbench predict`` can use its runs);
- ``run(config, run_dir, *, resume, progress, preset) -> dict``: train (if it trains), evaluate
  and write the run directory (``depthbench.core.runs``), usually through
  :func:`train_and_evaluate` after :meth:`Method.preamble`;
- ``load_predictor(run_dir) -> (predictor, config)``: the finished run as a
  :data:`~depthbench.methods.evaluation.Predictor`.

The base class owns the rest: :meth:`Method.default_run_id`, :meth:`Method.preamble` (data,
sparse source, seed) and :meth:`Method.execute`, the run lifecycle (``<id>.partial`` renamed when
complete; ``--resume`` / ``--force``). The config is layered defaults < preset < ablation <
``--set`` overrides; the effective config and the preset are saved in the run directory. A
preset may say what an ablation means at its scale in an ``ablations:`` mapping (name -> list of
``key=value``), which replaces the method's list for that name: the ``paper`` preset's
``teacher=depth`` is LeReS's official ResNet-50, the ``cpu`` preset's the depth-space network
depthbench ships.
"""

from __future__ import annotations

import hashlib
import os
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

from depthbench.core.config import load_config, preset_path, read_yaml
from depthbench.core.errors import ConfigError, InputError

__all__ = ["Method", "preset_dir", "build_config", "presets", "train_and_evaluate", "load_run_config",
           "networks_of", "RUN_CONFIG_KEYS", "device_spec"]

#: Keys ``config.yaml`` holds besides the config's own fields.
RUN_CONFIG_KEYS = ("method", "preset")


def preset_dir(method: str) -> Path:
    """Folder of a method's YAML presets."""
    return Path(str(resources.files("depthbench.methods") / "presets" / method))


def presets(method: str) -> list[str]:
    """The preset names of a method."""
    d = preset_dir(method)
    return sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []


def build_config(method_cls: Any, *, preset: str | None, ablation: str | None = None,
                 overrides: list[str] = ()) -> Any:
    """The effective config of a run: defaults < preset < ablation < overrides."""
    ablations: dict[str, list[str]] = dict(getattr(method_cls, "ablations", {"full": []}))
    preset_data: dict = {}
    if preset is not None:
        path = preset_path(preset, preset_dir(method_cls.name))
        preset_data = read_yaml(path)
        ablations.update(_preset_ablations(preset_data.pop("ablations", None) or {}, ablations, path))
    layered = []
    if ablation is not None:
        if ablation not in ablations:
            raise ConfigError(f"unknown ablation {ablation!r} for {method_cls.name}; known: {', '.join(ablations)}")
        layered += list(ablations[ablation])
        if hasattr(method_cls.config_class, "__dataclass_fields__") and "ablation" in \
                method_cls.config_class.__dataclass_fields__:
            layered.append(f"ablation={ablation}")
    layered += list(overrides)
    return load_config(method_cls.config_class, base=preset_data, overrides=layered)


def _preset_ablations(own: Any, known: dict[str, list[str]], path: Path) -> dict[str, list[str]]:
    """A preset's ``ablations:`` mapping, checked: known names, lists of ``key=value`` strings."""
    if not isinstance(own, dict):
        raise ConfigError(f"{path}: 'ablations' must map ablation names to lists of key=value overrides")
    for name, items in own.items():
        if name not in known:
            raise ConfigError(f"{path}: ablations: unknown ablation {name!r}; known: {', '.join(known)}")
        if not isinstance(items, list) or not all(isinstance(i, str) and "=" in i for i in items):
            raise ConfigError(f"{path}: ablations: {name}: expected a list of key=value strings, got {items!r}")
    return {name: list(items) for name, items in own.items()}


class Method:
    """Base class of every method plug-in (see the module docstring)."""

    name: ClassVar[str] = ""
    config_class: ClassVar[type] = object
    ablations: ClassVar[dict[str, list[str]]] = {"full": []}
    #: the method fits a model (its run has a seed, a checkpoint and training curves)
    trains: ClassVar[bool] = True
    #: the method reads a sparse depth source (``data.sparse_source``) for training or prediction
    uses_sparse: ClassVar[bool] = False
    #: ``depthbench predict`` can use its runs (metric depth per frame)
    predicts_depth: ClassVar[bool] = True
    #: the file whose presence marks a run complete (written last)
    completion_file: ClassVar[str] = "summary.json"

    @classmethod
    def default_run_id(cls, config: Any, *, preset: str | None = None) -> str:
        """``<method>_<ablation>_<dataset>[_<setting>]_<preset>[_s<seed>]`` (the seed when it trains)."""
        from depthbench.core.runs import run_id_for
        from depthbench.methods.data import run_setting

        data = getattr(config, "data", None)
        loop = getattr(config, "loop", None)
        return run_id_for(cls.name, data.dataset if data is not None else "none",
                          ablation=getattr(config, "ablation", "full"),
                          setting=run_setting(data) if data is not None else None, preset=preset,
                          seed=loop.seed if cls.trains and loop is not None else None)

    def preamble(self, cfg: Any):
        """What every run does first: resolve the data (training sequences and poses only if the
        method trains), check the sparse source of a sparse method, seed everything.

        Returns:
            the :class:`~depthbench.methods.data.ResolvedData`.
        """
        from depthbench.methods.data import resolve_data
        from depthbench.methods.training import seed_everything

        data = resolve_data(cfg.data, need_train=self.trains, need_poses=self.trains)
        if self.uses_sparse and data.sparse_source is None:
            probe = (data.train or data.test)[0]
            from depthbench.methods.data import NO_SPARSE_HINT

            raise InputError(probe, f"has no sparse depth source for {self.name}: {NO_SPARSE_HINT}")
        if self.trains and hasattr(cfg, "loop"):
            seed_everything(cfg.loop.seed)
        return data

    def run(self, cfg: Any, run_dir: Path, *, resume: bool = False, progress: bool = True,
            preset: str | None = None) -> dict:
        """Train (if it trains), evaluate and write the run into ``run_dir`` (the working folder)."""
        raise NotImplementedError

    @classmethod
    def load_predictor(cls, run_dir: Path, *, device: str = "cpu"):
        """``(predictor, config)`` of a finished run (``depthbench predict``), its networks on ``device``."""
        raise InputError(run_dir, f"method {cls.name!r} has no saved model to predict with")

    def execute(self, cfg: Any, run_dir: str | os.PathLike, *, preset: str | None = None, resume: bool = False,
                force: bool = False, progress: bool = True) -> dict:
        """Run with the lifecycle: write into ``<run_dir>.partial`` and rename it to ``run_dir``
        once complete; an existing run is refused unless ``resume`` (continue it) or ``force``
        (replace it whole, the old one kept until the new one completes).

        A fresh run that fails before its first checkpoint (bad input, an early interruption)
        leaves nothing behind; one that has a checkpoint stays as ``<run_dir>.partial`` to be
        resumed. Under ``torchrun`` rank 0 alone checks, writes and renames; the other ranks train
        in the same working folder.
        """
        import shutil

        from depthbench.core.io import partial_name
        from depthbench.core.runs import claim_run_dir, complete_run_dir
        from depthbench.methods.training import CHECKPOINT_NAME

        final = Path(run_dir)
        if int(os.environ.get("RANK", "0")) != 0:
            return self.run(cfg, partial_name(final), resume=resume, progress=False, preset=preset)
        work = claim_run_dir(final, resume=resume, force=force, marker=self.completion_file)
        try:
            result = self.run(cfg, work, resume=resume, progress=progress, preset=preset)
        except BaseException:
            if not resume and not (work / CHECKPOINT_NAME).exists():
                shutil.rmtree(work, ignore_errors=True)
            raise
        complete_run_dir(work, final, marker=self.completion_file)
        return result


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def networks_of(cfg_dict: dict) -> dict[str, dict]:
    """Every network a config names, with its checkpoint file and sha256.

    Any mapping with a string ``network`` counts (``student``, ``teacher``; a top-level
    ``network`` is named ``network``): ``{"network", "checkpoint", "file", "sha256"}`` (file and
    sha256 None for a random initialisation or a checkpoint that is not a single file).
    """
    from depthbench.methods.selfsup import resolve_checkpoint

    out: dict[str, dict] = {}

    def visit(node: Any, where: str) -> None:
        if not isinstance(node, dict):
            return
        if isinstance(node.get("network"), str):
            spec = node.get("checkpoint", "")
            spec = spec if isinstance(spec, str) else ""
            path = None
            try:
                path = resolve_checkpoint(spec)
            except InputError:
                path = None
            is_file = path is not None and Path(path).is_file()
            out[where or "network"] = {"network": node["network"], "checkpoint": spec,
                                       "file": str(path) if path is not None else None,
                                       "sha256": _sha256(Path(path)) if is_file else None}
        for key, value in node.items():
            visit(value, f"{where}.{key}" if where else key)

    visit(cfg_dict, "")
    return out


def train_and_evaluate(*, method: str, cfg: Any, run_dir: Path, data, task=None, train_set=None,
                       predictor: Any, ablation: str = "full", scalings: tuple[str, ...] = ("none", "median"),
                       primary: str = "none", sparse_source: str | None = None, extra: dict | None = None,
                       resume: bool = False, progress: bool = True, preset: str | None = None,
                       depth_range: tuple[float, float] | None = None, oracle_depth: bool = False) -> dict:
    """The skeleton every method's ``run`` shares.

    Saves the effective config (and the preset), trains ``task`` on ``train_set`` with the shared
    loop (skipped when ``task`` is None: training-free methods), evaluates ``predictor()`` on the
    test sequences under each scaling and writes the summary with the run's provenance: preset,
    train / test sequences, pose source (and whether it is GT, and which non-GT metric sources
    the data offer), sparse source (and whether it is GT-derived), every network's checkpoint
    file and sha256, device, seed, the parameter count of each trained module and the wall time
    of training and evaluation (git commit, dirty flag and versions come with every summary).

    Args:
        predictor: a callable returning the :data:`~depthbench.methods.evaluation.Predictor`
            (called after training).
        sparse_source: the sparse source the method reads (None: it reads none).
        extra: more summary fields; a callable is called after training (for learned values).
        depth_range: (min_depth_m, max_depth_m) of a metric predictor: the summary's
            ``prediction_range`` says how much of the prediction sits at the bounds (and the
            headline warns above 5 %).
        oracle_depth: the predictor reads GT depth (an oracle network): it gets ``depth_m``.
    Returns:
        ``{"headline": str, "results": {scaling: EvalResult}}``.
    """
    import time

    import numpy as np

    from depthbench.core.config import to_dict
    from depthbench.core.runs import RunWriter
    from depthbench.datasets.format import Sequence
    from depthbench.methods.evaluation import bounds_warning, count_at_bounds, evaluate_and_record, range_report
    from depthbench.methods.training import dist_context, finish_distributed, fit

    run_dir = Path(run_dir)
    started = time.perf_counter()
    ctx = dist_context(device_spec(cfg))
    if not ctx.is_main:  # under torchrun: the other ranks train; rank 0 alone evaluates and writes
        if task is not None:
            fit(task, train_set, cfg.loop, run_dir, resume=resume, progress=False, ctx=ctx)
        finish_distributed(ctx)
        return {"headline": f"rank {ctx.rank} done", "results": {}}
    config = to_dict(cfg)
    writer = RunWriter(run_dir, resume=resume)
    writer.write_config(config | {"method": method, "preset": preset})
    with writer:
        if task is not None:
            fit(task, train_set, cfg.loop, run_dir, run_writer=writer, resume=resume, progress=progress, ctx=ctx)
            for m in task.modules().values():
                m.eval()
        predict = predictor()
        counts = np.zeros(3, np.int64)
        if depth_range is not None:
            inner = predict

            def predict(images, K, extras):
                out = inner(images, K, extras)
                counts[:] += count_at_bounds(out, *depth_range)
                return out

        results = evaluate_and_record(predict, data.test, dataset=cfg.data.dataset, writer=writer,
                                      size=cfg.data.resize, scalings=tuple(scalings), primary=primary,
                                      eval_stride=cfg.data.eval_stride, sparse_source=sparse_source,
                                      device=ctx.device, oracle_depth=oracle_depth)
        fields = extra() if callable(extra) else dict(extra or {})
        if depth_range is not None:
            fields["prediction_range"] = range_report(counts, *depth_range)
        sparse_gt = None
        if sparse_source is not None:
            sparse_gt = Sequence(data.test[0]).sparse_info(sparse_source)["gt_derived"]
        provenance = {
            "preset": preset,
            "trains": task is not None,
            "train": [p.stem for p in data.train] if task is not None else [],
            "test": [p.stem for p in data.test],
            "train_skipped": list(data.skipped) if task is not None else [],
            "pose_source": data.pose_source if task is not None else None,
            "pose_source_is_gt": (data.pose_source == "gt") if task is not None else None,
            "metric_pose_sources": list(data.metric_pose_sources),
            "sparse_source": sparse_source,
            "sparse_gt_derived": sparse_gt,
            "networks": networks_of(config),
            "device": str(ctx.device),
            "data": data.describe(),
        }
        if task is not None:  # the size of what was trained, for a fair comparison of methods
            # what the optimiser updates: a frozen module (ladder rungs A-C's student) counts 0
            optimised = {id(p) for group in task.param_groups() for p in group["params"]}
            provenance["trained_parameters"] = {name: sum(p.numel() for p in m.parameters() if id(p) in optimised)
                                                for name, m in task.modules().items()}
        provenance["wall_s"] = round(time.perf_counter() - started, 1)
        for key, value in provenance.items():
            fields.setdefault(key, value)
        if not results:  # no test sequence has GT depth: trained, not scored
            fields["scored"] = False
            primary = None
        if ctx.distributed:
            fields.setdefault("world_size", ctx.world_size)
        writer.write_summary(method=method, dataset=cfg.data.dataset, ablation=ablation,
                             setting=data.setting or None, seed=cfg.loop.seed if hasattr(cfg, "loop") else None,
                             primary_scaling=primary, extra=fields)
    finish_distributed(ctx)
    if not results:
        return {"headline": "trained; not scored (no test sequence has GT depth)", "results": {}}
    main = results.get(primary) or next(iter(results.values()))
    m = main.summary["metrics"]
    headline = f"abs_rel {m['abs_rel']['mean']:.3f}, rmse {m['rmse']['mean']:.3f} m ({main.scaling})"
    warning = bounds_warning(fields.get("prediction_range", {}))
    if "none" in results and primary != "none":
        headline += f"; unscaled abs_rel {results['none'].summary['metrics']['abs_rel']['mean']:.3f}"
    if "median" in results:
        ratio = results["median"].summary["scale"].get("median")
        headline += f"; median ratio {ratio:.3f}" if isinstance(ratio, float) else ""
    if warning:
        headline += f"; {warning}"
    return {"headline": headline, "results": results}


def load_run_config(method_cls: Any, run_dir: Path) -> Any:
    """The effective config a run saved (``config.yaml``), as the method's config dataclass."""
    from depthbench.core.config import from_dict, read_yaml

    path = Path(run_dir) / "config.yaml"
    saved = read_yaml(path)
    for key in RUN_CONFIG_KEYS:
        saved.pop(key, None)
    return from_dict(method_cls.config_class, saved, where=str(path))


def device_spec(cfg: Any) -> str:
    """The device spec of a method config: ``loop.device``, else its ``device`` field, else ``auto``."""
    loop = getattr(cfg, "loop", None)
    return getattr(loop, "device", None) or getattr(cfg, "device", "auto")
