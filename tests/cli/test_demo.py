"""The demo's job planning: its own output folder, done work reused, interrupted runs restarted."""

from __future__ import annotations

import shutil

from depthbench.cli.demo import _jobs, _report_argv
from depthbench.cli.main import build_parser
from depthbench.datasets.format import Sequence, add_sources


def _plan(out, *extra):
    args = build_parser().parse_args(["demo", "--quick", "--out", str(out), *extra])
    return args, _jobs(args, out)


def test_demo_reuses_done_work_and_restarts_interrupted_runs(tmp_path, small_sequence):
    out = tmp_path / "demo"
    args, (synth, prepare, methods) = _plan(out)
    assert args.leaderboards is None  # the report goes to OUT/leaderboards, never the committed folder
    assert [j.label for j in synth] == [f"synth euroc-asl {s}" for s in ("V1_01_easy", "V1_02_medium", "V2_01_easy")]
    assert [j.label for j in prepare] == ["prepare euroc"] and prepare[0].after == tuple(j.label for j in synth)
    assert all(j.after == ("prepare euroc",) for j in methods)  # each run waits for its data only
    labels = sorted(j.label for j in methods)
    assert labels == ["monodepth2 euroc", "selftune full euroc", "selftune no-lc euroc", "selftune photo-only euroc",
                      "selftune scratch euroc", "teacher-median euroc", "vi-depth-ga euroc"]
    runs = out / "runs"
    # one complete run, one interrupted run, one converted sequence
    (runs / "selftune_full_euroc_paper_cpu_s0").mkdir(parents=True)
    (runs / "selftune_full_euroc_paper_cpu_s0" / "summary.json").write_text("{}")
    (runs / "monodepth2_full_euroc_paper_cpu_s0.partial").mkdir()
    (out / "data" / "euroc").mkdir(parents=True)
    done = shutil.copy(small_sequence, out / "data" / "euroc" / "V1_01_easy.h5")  # converted with the VINS points
    with Sequence(done) as seq:
        vins = seq.sparse_source("vio-sim")
    add_sources(done, sparse={"vins": vins})
    _, (_, prepare, methods) = _plan(out)
    by_label = {j.label: list(j.argv) for j in methods}
    assert "selftune full euroc" not in by_label  # complete: not redone
    assert by_label["monodepth2 euroc"][-1] == "--force"  # interrupted: started over
    assert "--force" not in by_label["teacher-median euroc"]
    (argv,) = [list(j.argv) for j in prepare]  # prepare never overwrites: only the missing sequences
    assert argv[argv.index("--sequences") + 1:argv.index("--poses")] == ["V1_02_medium", "V2_01_easy"]
    assert argv[-1] != "--force"
    shutil.copy(small_sequence, out / "data" / "euroc" / "V1_02_medium.h5")  # converted without the VINS points
    _, (_, prepare, _) = _plan(out)
    (argv,) = [list(j.argv) for j in prepare]  # replaced on purpose, with its sparse source
    assert argv[argv.index("--sequences") + 1:argv.index("--poses")] == ["V1_02_medium", "V2_01_easy"]
    assert argv[-1] == "--force"
    _, (_, prepare, methods) = _plan(out, "--fresh")
    assert len(methods) == 7 and all(j.argv[-1] == "--force" for j in methods)
    assert prepare[0].argv[-1] == "--force"


def test_demo_reports_into_its_own_folder(tmp_path):
    out = tmp_path / "demo"
    args, _ = _plan(out)
    assert _report_argv(args, out) == ["report", "--runs", str(out / "runs"), "--out", str(out / "leaderboards"),
                                       "--force"]
    args, _ = _plan(out, "--leaderboards", str(tmp_path / "leaderboards"))
    assert _report_argv(args, out)[-2:] == ["--out", str(tmp_path / "leaderboards")]  # checked, not forced


def test_demo_refuses_no_slots(tmp_path, capsys):
    from depthbench.cli.main import main

    assert main(["demo", "--jobs", "0", "--out", str(tmp_path / "demo")]) == 2
    assert "--jobs must be >= 1, got 0" in capsys.readouterr().err
    assert not (tmp_path / "demo").exists()  # nothing written
