"""``depthbench run`` end to end: run ids with the preset, refusals, --force, --resume after a kill,
provenance in the summary, custom splits, --dataset typos."""

from __future__ import annotations

import hashlib
import json
import platform

import pytest

from depthbench.cli.main import main
from depthbench.core.runs import read_run


def _teacher(root, ckpt, runs, *extra):
    return ["run", "teacher-median", "--dataset", "synthetic", "--preset", "tiny", "--runs", str(runs),
            "--no-progress", "--set", f"data.root={root}", "--set", f"teacher.checkpoint={ckpt}",
            "--set", "teacher.network=tiny", "--set", "teacher.size=[64, 96]", *extra]


def _selftune(root, ckpt, runs, *extra):
    return ["run", "selftune", "--dataset", "synthetic", "--preset", "tiny", "--runs", str(runs), "--no-progress",
            "--set", f"data.root={root}", "--set", f"student.checkpoint={ckpt}", "--set",
            f"teacher.checkpoint={ckpt}", *extra]


def test_a_run_is_never_overwritten_without_force(synthetic_root, tiny_checkpoint, tmp_path, capsys):
    runs = tmp_path / "runs"
    # a run that fails on its input leaves nothing to resume, nor anything in the way
    assert main(_teacher(tmp_path / "no-data", tiny_checkpoint, runs)) == 2
    assert "test sequence V2_01_easy of synthetic/euroc-paper is not converted" in capsys.readouterr().err
    assert list(runs.iterdir()) == []
    assert main(_teacher(synthetic_root, tiny_checkpoint, runs)) == 0
    run_dir = runs / "teacher-median_full_synthetic_tiny"
    first = (run_dir / "summary.json").read_text()
    capsys.readouterr()
    assert main(_teacher(synthetic_root, tiny_checkpoint, runs)) == 2
    err = capsys.readouterr().err
    assert err == (f"depthbench run: error: {run_dir}: exists (a complete run): a run is never overwritten; "
                   "--force replaces it\n")
    assert (run_dir / "summary.json").read_text() == first
    assert main(_teacher(synthetic_root, tiny_checkpoint, runs, "--force")) == 0
    assert sorted(p.name for p in runs.iterdir()) == ["teacher-median_full_synthetic_tiny"]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["created_utc"] >= json.loads(first)["created_utc"]
    # what the run recorded about itself
    assert summary["preset"] == "tiny" and summary["setting"] == "euroc-paper"
    assert summary["train"] == [] and summary["test"] == ["V2_01_easy"] and summary["trains"] is False
    assert summary["pose_source"] is None and summary["metric_pose_sources"] == ["vio-sim"]
    assert summary["sparse_source"] is None and summary["device"] == "cpu"
    net = summary["networks"]["teacher"]
    assert net["network"] == "tiny" and net["file"] == str(tiny_checkpoint)
    assert net["sha256"] == hashlib.sha256(tiny_checkpoint.read_bytes()).hexdigest()
    assert {"git_commit", "git_dirty", "versions"} <= set(summary) and "torch" in summary["versions"]
    import torch.backends.cpu  # the machine kind its last digits depend on

    assert summary["machine"]["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert summary["machine"]["arch"] == platform.machine()
    assert summary["machine"]["torch_threads"] == torch.get_num_threads()
    assert read_run(run_dir).config["preset"] == "tiny"


def test_a_killed_run_is_skipped_by_report_and_resumed_without_doubled_curves(
        synthetic_root, tiny_checkpoint, tmp_path, capsys, monkeypatch):
    from depthbench.methods.selftune import _SelfTuneTask

    runs = tmp_path / "runs"
    original = _SelfTuneTask.training_step

    def killed(self, batch, step):
        if step == 5:  # in the second epoch, after the first checkpoint
            raise KeyboardInterrupt
        return original(self, batch, step)

    monkeypatch.setattr(_SelfTuneTask, "training_step", killed)
    assert main(_selftune(synthetic_root, tiny_checkpoint, runs)) == 130
    monkeypatch.setattr(_SelfTuneTask, "training_step", original)
    run_id = "selftune_full_synthetic_tiny_s0"
    assert [p.name for p in runs.iterdir()] == [f"{run_id}.partial"]
    capsys.readouterr()
    assert main(["report", "--runs", str(runs), "--out", str(tmp_path / "lb"), "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert "0 run(s)" in out
    assert f"skipped 1 incomplete run folder(s) (unfinished, or no summary.json): {run_id}.partial" in out
    assert main(_selftune(synthetic_root, tiny_checkpoint, runs)) == 2
    assert "holds an interrupted run: --resume continues it" in capsys.readouterr().err
    assert main(_selftune(synthetic_root, tiny_checkpoint, runs, "--resume")) == 0
    assert [p.name for p in runs.iterdir()] == [run_id]
    run = read_run(runs / run_id)
    assert list(run.curves()["step"]) == list(range(8))  # 2 epochs of 4 steps, each logged once
    assert run.summary["train"] == ["V1_01_easy", "V1_02_medium"] and run.summary["pose_source"] == "vio-sim"
    assert run.summary["pose_source_is_gt"] is False
    # --resume with the path alone: nothing left to resume
    assert main(["run", "selftune", "--resume", str(runs / run_id)]) == 2
    assert "is a complete run: nothing to resume (--force replaces it)" in capsys.readouterr().err


def test_resume_refuses_other_options_than_the_saved_config(synthetic_root, tiny_checkpoint, tmp_path, capsys):
    runs = tmp_path / "runs"
    work = runs / "selftune_full_synthetic_tiny_s0.partial"
    work.mkdir(parents=True)
    (work / "config.yaml").write_text("method: teacher-median\n")
    assert main(_selftune(synthetic_root, tiny_checkpoint, runs, "--resume")) == 2
    assert f"{work}: is a teacher-median run, not selftune" in capsys.readouterr().err
    assert main(["run", "selftune", "--resume", str(work), "--preset", "cpu"]) == 2
    assert "give no --dataset, --preset, --ablation, --set or --run-dir with it" in capsys.readouterr().err


def test_a_custom_split_is_recorded_as_custom(synthetic_root, tiny_checkpoint, tmp_path):
    runs = tmp_path / "runs"
    argv = _teacher(synthetic_root, tiny_checkpoint, runs, "--set", "data.test=V1_01_easy,V2_01_easy")
    assert main(argv) == 0
    (run_dir,) = runs.iterdir()
    assert run_dir.name.startswith("teacher-median_full_synthetic_custom-") and run_dir.name.endswith("_tiny")
    summary = read_run(run_dir).summary
    assert summary["setting"] == "custom" and summary["test"] == ["V1_01_easy", "V2_01_easy"]


def test_dataset_typo_gets_did_you_mean(capsys):
    assert main(["run", "selftune", "--dataset", "eurco", "--preset", "tiny"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown dataset 'eurco' (did you mean 'euroc'?)" in err


@pytest.mark.parametrize("name", ["selftune", "monodepth2", "sparse-completion", "vi-depth-ga", "teacher-median",
                                  "pretrain-teacher"])
def test_every_method_follows_the_contract(name):
    from depthbench.methods.base import Method
    from depthbench.methods.registry import METHODS

    cls = METHODS.get(name)
    assert issubclass(cls, Method) and isinstance(cls.trains, bool) and isinstance(cls.uses_sparse, bool)
    assert cls.default_run_id(cls.config_class(), preset="tiny").endswith("_tiny" + ("_s0" if cls.trains else ""))
    if cls.predicts_depth:  # predict works for it: it rebuilds its predictor from the run folder
        assert cls.load_predictor.__func__ is not Method.load_predictor.__func__
