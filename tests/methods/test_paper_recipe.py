"""The paper's recipe: every method x preset x ablation resolves and builds; `--preset paper` runs."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
import torch

from depthbench.cli.main import main
from depthbench.core.errors import ConfigError
from depthbench.methods.base import build_config, presets
from depthbench.methods.registry import METHODS
from depthbench.methods.selfsup import RELEASE_DIR, load_network, needs_gt_depth, resolve_checkpoint
from depthbench.methods.selftune import NetConfig


def _networks(cfg, prefix=""):
    """(config key, network, checkpoint spec, args, space) of every network a method config names."""
    found = []
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if isinstance(value, NetConfig):
            found.append((f"{prefix}{f.name}", value.network, value.checkpoint, value.args, value.space))
        elif dataclasses.is_dataclass(value):
            found += _networks(value, f"{prefix}{f.name}.")
        elif f.name == "network" and isinstance(value, str):  # monodepth2, pretrain-teacher
            found.append((f"{prefix}network", value, "", getattr(cfg, "network_args", {}), getattr(cfg, "space", None)))
    return found


def _configs():
    for name in METHODS.names():
        cls = METHODS.get(name)
        for preset in presets(name):
            for ablation in getattr(cls, "ablations", None) or [None]:
                yield name, preset, ablation, build_config(cls, preset=preset, ablation=ablation)


def test_every_method_preset_and_ablation_resolves_and_builds_its_networks(official_env):
    loaded: dict[tuple, torch.nn.Module] = {}
    resolved: dict[tuple[str, str, str | None], dict[str, tuple]] = {}
    for method, preset, ablation, cfg in _configs():
        nets = resolved.setdefault((method, preset, ablation), {})
        for key, network, spec, args, space in _networks(cfg):
            path = resolve_checkpoint(spec, f"{key}.checkpoint")
            nets[key] = (network, None if path is None else path.name, space)
            if path is not None:
                assert path.parent in (RELEASE_DIR, official_env.pretrained), (method, preset, key, path)
            cache_key = (network, spec, json.dumps(args, sort_keys=True), space)
            if cache_key not in loaded:
                loaded[cache_key] = load_network(network, spec, args, key=f"{key}.checkpoint", space=space).eval()
                net = loaded[cache_key]
                official = spec.startswith("official:")
                image = official_env.image if official else torch.rand(1, 3, 64, 96)
                extra = {"gt_depth_m": torch.rand(1, 1, 64, 96) + 0.5} if needs_gt_depth(net) else {}
                with torch.no_grad():  # official files: the image their outputs were recorded on
                    out = net.forward_multiscale(image, **extra)[0]
                assert out.shape[:2] == (1, 1) and torch.isfinite(out).all() and float(out.min()) >= 0, cache_key
                if official:
                    assert torch.equal(out, official_env.outputs[spec.split(":", 1)[1]])
        if method == "sparse-completion":  # its network is not a registered one: built by the method
            from depthbench.methods.sparse_completion import CompletionNet

            assert sum(p.numel() for p in CompletionNet().parameters()) > 0
    assert {m for m, _, _ in resolved} == set(METHODS.names())
    # selftune (with the ladder's 7 rungs), monodepth2, completion, GA, median; pretrain
    assert len(resolved) >= 3 * (9 + 7 + 3 + 1 + 1 + 2) + 4
    assert resolved[("selftune", "cpu", "ladder-A")]["student"] == ("oracle:sigma=0", None, "inverse")
    assert resolved[("selftune", "cpu", "ladder-D-oracle0.2")]["teacher"] == ("oracle:sigma=0.2", None, "inverse")

    paper = resolved[("selftune", "paper", "full")]
    assert paper["student"] == ("midas_small", "midas_v21_small_256.pt", "inverse")
    assert paper["teacher"] == ("midas_large", "midas_v21_384.pt", "inverse")
    assert resolved[("selftune", "paper", "teacher=depth")]["teacher"] == ("leres", "res50.pth", "depth")
    assert resolved[("selftune", "paper", "scratch")]["student"] == ("midas_small", None, "inverse")
    assert resolved[("selftune", "cpu", "teacher=depth")]["teacher"] == ("teacher_large", "teacher-depth.pt", "depth")
    assert resolved[("teacher-median", "paper", "full")]["teacher"] == ("midas_large", "midas_v21_384.pt", "inverse")
    assert resolved[("teacher-median", "paper", "teacher=depth")]["teacher"] == ("leres", "res50.pth", "depth")
    assert resolved[("vi-depth-ga", "paper", "full")]["teacher"] == ("midas_large", "midas_v21_384.pt", "inverse")
    assert resolved[("monodepth2", "paper", "full")]["network"] == ("resnet18_md2", None, None)


def test_paper_preset_sizes_and_recipe():
    from depthbench.methods.selftune import SelfTune

    cfg = build_config(SelfTune, preset="paper")
    assert cfg.data.size == (256, 384) and cfg.data.frame_step == 1
    assert (cfg.student.size, cfg.teacher.size) == ((160, 256), (256, 384))  # MiDaS small 256, large 384
    assert (cfg.loss.w_d, cfg.loss.w_sm, cfg.loss.w_c) == (0.001, 0.01, 0.01)
    assert (cfg.loop.epochs, cfg.loop.batch_size, cfg.loop.lr) == (15, 8, 1e-4)
    assert (cfg.loop.device, cfg.loop.amp) == ("auto", "off")
    depth = build_config(SelfTune, preset="paper", ablation="teacher=depth")
    assert depth.teacher == NetConfig("leres", "official:res50", (448, 448), "depth")
    assert depth.ablation == "teacher=depth" and depth.student == cfg.student


def test_preset_ablations_are_checked(tmp_path):
    from depthbench.methods.selftune import SelfTune

    bad = tmp_path / "bad.yaml"
    bad.write_text("ablations:\n  teacher=lidar: [teacher.space=depth]\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: ablations: unknown ablation 'teacher=lidar'; known: full, "):
        build_config(SelfTune, preset=str(bad))
    bad.write_text("ablations:\n  no-lc: loss.w_c=0\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: ablations: no-lc: expected a list of key=value strings"):
        build_config(SelfTune, preset=str(bad))
    good = tmp_path / "good.yaml"
    good.write_text("loss:\n  w_c: 0.5\nablations:\n  no-lc: [loss.w_c=0, loss.w_sm=0]\n")
    assert build_config(SelfTune, preset=str(good)).loss.w_c == 0.5
    cfg = build_config(SelfTune, preset=str(good), ablation="no-lc")
    assert (cfg.loss.w_c, cfg.loss.w_sm, cfg.loss.w_d) == (0.0, 0.0, 0.001)


def test_paper_preset_without_the_official_files_is_one_line(synthetic_root, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DEPTHBENCH_CACHE", str(tmp_path / "cache"))
    run_dir = tmp_path / "run"
    code = main(["run", "teacher-median", "--preset", "paper", "--dataset", "synthetic", "--no-progress",
                 "--set", f"data.root={synthetic_root}", "--run-dir", str(run_dir)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1
    assert err.startswith(f"depthbench run: error: {tmp_path}/cache/pretrained/midas_v21_384.pt: missing official "
                          "checkpoint midas_v21_384.pt (MiDaS v2.1 large), published by isl-org/MiDaS")
    assert err.rstrip().endswith("or pass --set teacher.checkpoint=PATH")
    assert not run_dir.exists()


def test_paper_preset_runs_two_steps_on_cpu(official_env, synthetic_root, tmp_path):
    """`--preset paper` end to end with the official-format files, overriding only what a CPU test needs:
    the tiny synthetic data's 64 x 96 working size for every network, batch 1, two steps (one
    warm-up step of the metric head, so that the second one trains the student with the teacher),
    four frames for the normalisation statistics, no loader processes, a curve row per step."""
    from depthbench.core.runs import read_run
    from depthbench.methods.networks import build_network
    from depthbench.methods.selfsup import MetricHead
    from depthbench.methods.training import load_modules

    run_dir = tmp_path / "paper"
    sets = ["data.root=" + str(synthetic_root), "data.size=[64, 96]", "student.size=[64, 96]",
            "teacher.size=[64, 96]", "loop.batch_size=1", "loop.epochs=1", "loop.max_steps_per_epoch=2",
            "loop.num_workers=0", "loop.log_every=1", "norm.warmup_steps=1", "norm.stat_frames=4"]
    code = main(["run", "selftune", "--preset", "paper", "--dataset", "synthetic", "--device", "cpu",
                 "--no-progress", "--run-dir", str(run_dir), *[a for s in sets for a in ("--set", s)]])
    assert code == 0
    run = read_run(run_dir)
    config = run.config
    assert config["student"]["checkpoint"] == "official:midas_v21_small_256"
    assert (config["teacher"]["network"], config["teacher"]["checkpoint"]) == ("midas_large", "official:midas_v21_384")
    assert (config["loop"]["lr"], config["loss"]["w_d"], config["loop"]["device"]) == (1e-4, 0.001, "cpu")
    curves = run.curves()
    assert list(curves["step"]) == [0, 1]
    assert math.isfinite(curves["distill"][1]) and curves["distill"][1] > 0  # the teacher took part
    assert all(math.isfinite(v) for v in curves["total"])
    ev = run.evaluation("none")
    assert ev["n_frames"] == 8 and math.isfinite(ev["metrics"]["abs_rel"]["mean"])
    student = build_network("midas_small")
    head = MetricHead(0.1, 10.0)
    load_modules(run_dir, {"student": student, "head": head})
    official = official_env.networks["midas_v21_small_256"].state_dict()
    trained = student.state_dict()
    key = "scratch.output_conv.4.weight"
    assert not torch.equal(trained[key], official[key])  # one optimiser step moved the official weights
    assert float((trained[key] - official[key]).abs().max()) < 1e-3  # ... by about the learning rate
