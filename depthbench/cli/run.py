"""``depthbench run``: train and evaluate a method (or pretrain the teacher), writing a run directory."""

from __future__ import annotations

import argparse

HELP = "train and evaluate a method (or pretrain the teacher), writing a run directory"
EXAMPLES = """\
  depthbench run selftune --dataset euroc --preset cpu
  depthbench run selftune --dataset euroc --ablation no-lc --preset cpu
  depthbench run teacher-median --dataset scannet --preset cpu
  depthbench run pretrain-teacher --preset release-teacher --run-dir runs/teacher-release
  depthbench run selftune --dataset euroc --preset cpu --set loop.epochs=2 --set loss.w_c=0.02
  depthbench run selftune --dataset euroc --preset cpu --set data.train=V1_01_easy --set data.test=V2_01_easy
  depthbench run selftune --resume runs/selftune_full_euroc_cpu_s0
  depthbench run selftune --dataset euroc --preset cpu --force
  depthbench run selftune --dataset euroc --preset paper --device cuda   # official MiDaS files, on a GPU
  depthbench run selftune --dataset euroc --preset paper --set loop.amp=bf16

data: data.setting names a split of depthbench/datasets/splits/DATASET/ (default: the dataset's
own, e.g. euroc 'paper'); data.train / data.test replace its train / test sequences (a
comma-separated list). A split that is not exactly a setting's is recorded as 'custom'.

run directory: RUNS/<method>_<ablation>_<dataset>[_<setting>]_<preset>[_s<seed>] (or --run-dir),
written as <dir>.partial and renamed when complete. An existing run is never overwritten:
--resume continues an interrupted one, --force replaces one (the old run stays until the new one
is complete)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("method", help="method name (see 'depthbench list methods')")
    parser.add_argument("--dataset", help="dataset to train and test on (data.dataset)")
    parser.add_argument("--preset", help="a preset of the method (tiny | cpu | paper | ...)")
    parser.add_argument("--ablation", help="a named ablation of the method (e.g. no-lc)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override any config key (dots for nesting; lists comma-separated); repeatable")
    parser.add_argument("--runs", default="runs", help="root of run directories (default: runs)")
    parser.add_argument("--run-dir", help="the run directory (default: RUNS/<default run id>)")
    parser.add_argument("--resume", nargs="?", const=True, default=None, metavar="RUN",
                        help="continue an interrupted run from its checkpoint (RUN, or the run these options name)")
    parser.add_argument("--force", action="store_true", help="replace an existing run of the same directory")
    parser.add_argument("--device", help="auto (CUDA when available; the default), cpu, cuda or cuda:N "
                                          "(loop.device, or device for methods that do not train)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def plan(args: argparse.Namespace):
    """What ``run`` would do: ``(method class, config, run directory, preset)``; opens no data."""
    from pathlib import Path

    from depthbench.core.config import from_dict, merge, parse_overrides, read_yaml, to_dict
    from depthbench.core.errors import ConfigError, InputError
    from depthbench.core.io import partial_name
    from depthbench.core.runs import run_id_of
    from depthbench.datasets.registry import DATASETS
    from depthbench.methods.base import RUN_CONFIG_KEYS, build_config
    from depthbench.methods.registry import METHODS

    method_cls = METHODS.get(args.method)
    fields = method_cls.config_class.__dataclass_fields__
    device = []
    if args.device:
        if "loop" not in fields and "device" not in fields:
            raise ConfigError(f"{args.method} takes no --device")
        device = [f"{'loop.' if 'loop' in fields else ''}device={args.device}"]
    if isinstance(args.resume, str):
        if args.set or args.preset or args.ablation or args.dataset or args.run_dir:
            raise ConfigError("--resume RUN continues a run with its saved config: give no --dataset, --preset, "
                              "--ablation, --set or --run-dir with it")
        final = Path(args.resume)
        final = final.with_name(run_id_of(final))
    else:
        overrides = list(args.set)
        if args.dataset:
            if "data" not in method_cls.config_class.__dataclass_fields__:
                raise ConfigError(f"{args.method} takes no --dataset")
            DATASETS.entry(args.dataset)  # an unknown name: "did you mean" and the known ones
            overrides.insert(0, f"data.dataset={args.dataset}")
        config = build_config(method_cls, preset=args.preset, ablation=args.ablation, overrides=overrides + device)
        final = Path(args.run_dir) if args.run_dir else Path(args.runs) / method_cls.default_run_id(
            config, preset=args.preset)
        if not args.resume:
            return method_cls, config, final, args.preset
    where = next((d for d in (partial_name(final), final) if (d / "config.yaml").exists()), None)
    if where is None:
        raise InputError(final, f"no interrupted run to resume (no {partial_name(final).name}/config.yaml)")
    saved = read_yaml(where / "config.yaml")
    if saved.get("method", args.method) != args.method:
        raise ConfigError(f"{where}: is a {saved['method']} run, not {args.method}")
    preset = saved.get("preset")
    for key in RUN_CONFIG_KEYS:
        saved.pop(key, None)
    saved = merge(saved, parse_overrides(device))  # the same run, maybe on another device
    resumed = from_dict(method_cls.config_class, saved, where=str(where / "config.yaml"))
    if args.resume is True and to_dict(resumed) != to_dict(config):
        raise ConfigError(f"{where}: its saved config differs from these options; resume it with "
                          f"'depthbench run {args.method} --resume {final}'")
    return method_cls, resumed, final, preset


def run(args: argparse.Namespace) -> int:
    import time

    from depthbench.core.heap import set_heap_policy

    method_cls, config, run_dir, preset = plan(args)
    # a run is network passes (training, teacher passes) until its evaluation, which sets "map"
    set_heap_policy("reuse")
    start = time.perf_counter()
    result = method_cls().execute(config, run_dir, preset=preset, resume=bool(args.resume), force=args.force,
                                  progress=not args.no_progress)
    summary = result.get("headline") if isinstance(result, dict) else None
    print(f"{args.method}: run directory {run_dir} ({time.perf_counter() - start:.0f} s)"
          + (f"; {summary}" if summary else ""))
    return 0
