"""What makes report rows trustworthy: provenance grouping, oracle marks, intervals, warnings, and an
output folder that is never destroyed."""

from __future__ import annotations

import csv
import io
import json
import math
import shutil
import subprocess

import pytest

from depthbench.cli.main import main
from depthbench.core.errors import InputError
from depthbench.core.runs import RunWriter, machine_kind, read_runs
from depthbench.report import build_report
from depthbench.report.names import oracle_reasons
from depthbench.report.tables import comparison_table, group_runs, render_markdown

from .conftest import make_evaluation, metric_values

_WRITERS_OWN = ("git_commit", "git_dirty", "machine")


def write_run(root, name, *, method="selftune", ablation="full", dataset="euroc", setting="paper", primary="none",
              base=0.2, seed=0, config=None, ci_half=0.01, n_frames=10, **fields):
    """A run with chosen provenance fields (defaults: a paper-split SelfTune run on VIO poses)."""
    summary = {"preset": "cpu", "trains": True, "train": ["V1_01_easy", "V1_02_medium"], "test": ["V2_01_easy"],
               "pose_source": "vins", "metric_pose_sources": ["vins"], "sparse_source": None,
               "git_commit": "a" * 40, "git_dirty": False}
    summary.update(fields)
    ev = make_evaluation(primary, metric_values(base), n_frames=n_frames)
    for m in ev["metrics"].values():
        m["ci95"] = [m["mean"] - ci_half, m["mean"] + ci_half]
    other = "median" if primary == "none" else "none"
    evals = {primary: ev, other: make_evaluation(other, metric_values(base * 1.1), n_frames=n_frames)}
    w = RunWriter(root / name)
    w.write_config(config or {"method": method, "loop": {"seed": seed, "lr": 1e-4}, "data": {"root": "data"}})
    path = w.write_summary(method=method, dataset=dataset, ablation=ablation, setting=setting, seed=seed,
                           primary_scaling=primary, evaluations=evals, extra={k: v for k, v in summary.items()
                                                                              if k not in _WRITERS_OWN})
    data = json.loads(path.read_text())  # git and machine fields are the writer's own: set as a test needs
    data.update({k: summary[k] for k in _WRITERS_OWN if k in summary})
    path.write_text(json.dumps(data))
    return root / name


def _csv(path):
    return list(csv.DictReader(io.StringIO(path.read_text())))


def test_rows_group_only_runs_of_identical_provenance(tmp_path):
    write_run(tmp_path, "a_s0", base=0.20, seed=0)
    write_run(tmp_path, "a_s1", base=0.30, seed=1, config={"method": "selftune", "loop": {"seed": 1, "lr": 1e-4},
                                                           "data": {"root": "/elsewhere"}})
    write_run(tmp_path, "same_seq", base=0.05, setting="custom", train=["V1_01_easy"], test=["V1_01_easy"])
    write_run(tmp_path, "tiny", base=0.9, preset="tiny")
    write_run(tmp_path, "gt_poses", base=0.15, pose_source="gt")
    write_run(tmp_path, "override", base=0.25, config={"method": "selftune", "loop": {"seed": 0, "lr": 1e-3}})
    entries = group_runs(read_runs(tmp_path)[0])
    assert sorted(e.run_ids for e in entries) == [["a_s0", "a_s1"], ["gt_poses"], ["override"], ["same_seq"],
                                                  ["tiny"]]
    seeds = next(e for e in entries if len(e.runs) == 2)
    assert seeds.mean("abs_rel") == pytest.approx(0.25)
    # two runs of 10 frames with intervals of half-width 0.01: sqrt(2 * 0.01^2) / 2
    lo, hi = seeds.ci95("abs_rel")
    assert (lo, hi) == pytest.approx((0.25 - math.sqrt(2) * 0.005, 0.25 + math.sqrt(2) * 0.005))
    assert seeds.n_frames() == 20
    table = comparison_table(entries)
    md = render_markdown(table)
    assert "| Method | Data | Scaling | Runs | Abs Rel ↓ |" in md  # a row of several runs shows the count
    assert "| SelfTune | EuRoC | metric | 2 | **0.250** |" in md  # ties with "override"
    assert "| SelfTune | EuRoC | metric | 1 | **0.250** |" in md
    assert "| SelfTune | EuRoC | metric | 1 | 0.900 |" in md  # the tiny preset
    assert "| SelfTune † | EuRoC | metric | 1 | 0.150 |" in md  # GT poses: an oracle row, not merged
    assert "| SelfTune | EuRoC (custom split) | metric | 1 | 0.050 |" in md  # its own data group


def test_oracle_rows_are_marked_explained_and_never_bold(tmp_path):
    write_run(tmp_path, "teacher", method="teacher-median", primary="median", base=0.01, trains=False,
              pose_source=None, seed=None)
    write_run(tmp_path, "gt_where_vio_exists", base=0.02, pose_source="gt")
    write_run(tmp_path, "ga_gt_points", method="vi-depth-ga", base=0.03, trains=False, seed=None,
              sparse_source="gt-sample-100", sparse_gt_derived=True)
    write_run(tmp_path, "oracle_student", base=0.04, config={"method": "selftune", "student": {"network": "oracle"}})
    write_run(tmp_path, "metric", method="monodepth2", base=0.30)
    write_run(tmp_path, "worse", method="sparse-completion", base=0.40, sparse_source="vins-points",
              sparse_gt_derived=False)
    write_run(tmp_path, "scannet_gt", dataset="scannet", setting="demo", base=0.10, pose_source="gt",
              metric_pose_sources=[])
    write_run(tmp_path, "scannet_md2", method="monodepth2", dataset="scannet", setting="demo", base=0.20,
              pose_source="gt", metric_pose_sources=[])
    out = tmp_path / "lb"
    build_report(tmp_path, out, figures_on=False)
    rows = {r["run_ids"]: r for r in _csv(out / "table1_comparison.csv")}
    assert rows["teacher"]["oracle_reasons"] == "GT median scaling"
    assert rows["gt_where_vio_exists"]["oracle_reasons"] == "trained on GT poses (vins available)"
    assert rows["ga_gt_points"]["oracle_reasons"] == "sparse depth sampled from GT (gt-sample-100)"
    assert rows["oracle_student"]["oracle_reasons"] == "oracle network (student.network=oracle)"
    for oracle in ("teacher", "gt_where_vio_exists", "ga_gt_points", "oracle_student"):
        assert (rows[oracle]["oracle"], rows[oracle]["marks"], rows[oracle]["best"]) == ("1", "†", "")
    # the second-worst EuRoC row takes every bold: the four better ones are oracles
    assert rows["metric"]["best"] == "abs_rel sq_rel rmse rmse_log a1 a2 a3" and rows["metric"]["marks"] == ""
    assert (rows["worse"]["oracle"], rows["worse"]["sparse_source"]) == ("0", "vins-points")
    # GT poses where the data have nothing else: marked, not an oracle, may be bold
    assert (rows["scannet_gt"]["marks"], rows["scannet_gt"]["oracle"]) == ("‡", "0")
    assert rows["scannet_gt"]["best"].startswith("abs_rel")
    md = (out / "table1_comparison.md").read_text()
    assert "| Teacher † | EuRoC | GT median | 0.010 |" in md and "| SelfTune ‡ | ScanNet | metric | **0.100** |" in md
    assert ("† Oracle, uses ground truth a deployed method would not have (never bold). Teacher: GT median scaling; "
            "VI-Depth GA: sparse depth sampled from GT (gt-sample-100); SelfTune: trained on GT poses (vins "
            "available), oracle network (student.network=oracle).  \n") in md
    assert "‡ Trained on GT poses: the data have no VIO poses (the paper's protocol). Monodepth2: trained on GT " \
           "poses (no VIO poses in the data); SelfTune: trained on GT poses (no VIO poses in the data).  \n" in md
    tex = (out / "table1_comparison.tex").read_text()
    assert r"Teacher\textsuperscript{\dag{}} & EuRoC" in tex and r"\ddag{} Trained on GT poses" in tex


def test_old_summaries_fall_back_to_names(tmp_path):
    """Runs written before the provenance fields: a gt-sample source is GT-derived, a seedless run
    did not train (its recorded pose source is not training supervision)."""
    run = write_run(tmp_path, "old_ga", method="vi-depth-ga", seed=None, sparse_source="gt-sample-100",
                    pose_source="gt")
    s = json.loads((run / "summary.json").read_text())
    for key in ("trains", "sparse_gt_derived", "metric_pose_sources"):
        s.pop(key, None)
    (run / "summary.json").write_text(json.dumps(s))
    (r,) = read_runs(tmp_path)[0]
    assert oracle_reasons(r) == ["sparse depth sampled from GT (gt-sample-100)"]


def test_intervals_and_frame_counts(tmp_path):
    write_run(tmp_path, "one", base=0.2, ci_half=0.02, n_frames=37)
    out = tmp_path / "lb"
    build_report(tmp_path, out, figures_on=False)
    (row,) = _csv(out / "table1_comparison.csv")
    assert (float(row["abs_rel_ci95_lo"]), float(row["abs_rel_ci95_hi"])) == (0.2 - 0.02, 0.2 + 0.02)
    assert float(row["a1_ci95_lo"]) == pytest.approx(0.78) and row["n_frames"] == "37"
    assert "[" not in (out / "table1_comparison.md").read_text().split("|--:|")[-1]  # no intervals without --ci
    shutil.rmtree(out)
    assert main(["report", "--runs", str(tmp_path), "--out", str(out), "--no-figures", "--ci"]) == 0
    md = (out / "table1_comparison.md").read_text()
    assert "| Method | Data | Scaling | Frames | Abs Rel ↓ | Sq Rel [m] ↓ | RMSE [m] ↓ |" in md
    assert "| SelfTune | EuRoC | metric | 37 | 0.200 [0.180, 0.220] |" in md
    tex = (out / "table1_comparison.tex").read_text()
    assert r"SelfTune & EuRoC & metric & 37 & 0.200 {\scriptsize [0.180, 0.220]} &" in tex
    assert json.loads((out / "manifest.json").read_text())["ci"] is True


def test_mixed_commits_and_a_dirty_tree_are_warned(tmp_path, capsys):
    write_run(tmp_path, "a", git_commit="a" * 40)
    write_run(tmp_path, "b", method="monodepth2", git_commit="b" * 40, git_dirty=True)
    assert main(["report", "--runs", str(tmp_path), "--out", str(tmp_path / "lb"), "--no-figures"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == ["report: warning: the runs come from 2 source versions: aaaaaaaaaaaa (1 run(s)), "
                   "bbbbbbbbbbbb (1 run(s))",
                   "report: warning: 1 run(s) were made from a modified working tree (git_dirty): b"]
    prov = json.loads((tmp_path / "lb" / "manifest.json").read_text())["provenance"]
    assert prov["git_commits"] == {"a" * 40: ["a"], "b" * 40: ["b"]} and prov["dirty_runs"] == ["b"]
    assert "**Warning:** the runs come from 2 source versions" in (tmp_path / "lb" / "README.md").read_text()


def test_runs_of_two_machine_kinds_are_warned_and_listed(tmp_path, capsys):
    # the same code gives other last digits on another CPU kind: a table mixing them says so
    avx2 = {"arch": "x86_64", "cpu": "AMD EPYC", "torch_cpu_capability": "AVX2", "torch_threads": 1}
    avx512 = {"arch": "x86_64", "cpu": "Intel Xeon", "torch_cpu_capability": "AVX512", "torch_threads": 1}
    write_run(tmp_path, "a", machine=avx2)
    write_run(tmp_path, "b", method="monodepth2", machine=avx512)
    write_run(tmp_path, "c", method="sparse-completion", machine=avx2)
    write_run(tmp_path, "d", method="vi-depth-ga", machine=dict(avx2, torch_threads=2))  # other bits too
    assert main(["report", "--runs", str(tmp_path), "--out", str(tmp_path / "lb"), "--no-figures"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == ["report: warning: the runs come from 3 machine kinds (their last digits can differ): "
                   "AMD EPYC, x86_64, AVX2, 1 thread(s) (2 run(s)); AMD EPYC, x86_64, AVX2, 2 thread(s) (1 run(s)); "
                   "Intel Xeon, x86_64, AVX512, 1 thread(s) (1 run(s))"]
    prov = json.loads((tmp_path / "lb" / "manifest.json").read_text())["provenance"]
    assert prov["machines"] == {"AMD EPYC, x86_64, AVX2, 1 thread(s)": ["a", "c"],
                                "AMD EPYC, x86_64, AVX2, 2 thread(s)": ["d"],
                                "Intel Xeon, x86_64, AVX512, 1 thread(s)": ["b"]}
    # a run written before machines were recorded is of an unknown kind
    assert machine_kind({"git_commit": "a" * 40}) == "unknown"
    assert machine_kind({"machine": {"arch": "x86_64", "cpu": None, "torch_cpu_capability": None}}) == "x86_64"


def test_an_output_folder_is_never_destroyed(tmp_path, capsys):
    runs, other = tmp_path / "runs", tmp_path / "other"
    write_run(runs, "a")
    write_run(runs, "b", method="monodepth2")
    write_run(other, "tiny", preset="tiny")
    out = tmp_path / "lb"
    build_report(runs, out, figures_on=False)
    build_report(runs, out, figures_on=False)  # the same run set again: fine
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # another run set (3 tiny runs in the repository root replaced the committed leaderboards)
    assert main(["report", "--runs", str(other), "--out", str(out), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert err == (f"depthbench report: error: {out}: holds the report of another run set (2 runs; not in this "
                   "one: a, b; new here: tiny); --force replaces it, or choose another --out\n")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    # a file the report did not write
    (out / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match=r"holds 1 file\(s\) depthbench report did not write \(notes.txt\)"):
        build_report(runs, out, figures_on=False)
    # --force replaces the report and keeps the file
    res = build_report(other, out, figures_on=False, force=True)
    assert res.kept == ["notes.txt"] and (out / "notes.txt").read_text() == "mine"
    assert [r["run_ids"] for r in _csv(out / "table1_comparison.csv")] == ["tiny"]
    assert not (tmp_path / "lb.partial").exists() and not (tmp_path / "lb.old").exists()
    # an edited report file
    (out / "notes.txt").unlink()
    (out / "table1_comparison.md").write_text("my edit")
    with pytest.raises(InputError, match="table1_comparison.md: was edited after depthbench report wrote it"):
        build_report(other, out, figures_on=False)
    # even --force never overwrites a file it did not write
    (out / "README.md").unlink()
    res = build_report(other, out, figures_on=False, force=True)
    (out / "README.md").unlink()
    manifest = json.loads((out / "manifest.json").read_text())
    del manifest["files"]["README.md"]
    (out / "manifest.json").write_text(json.dumps(manifest))
    (out / "README.md").write_text("a user's readme")
    with pytest.raises(InputError, match="README.md: was not written by depthbench report and would be overwritten"):
        build_report(other, out, figures_on=False, force=True)
    assert (out / "README.md").read_text() == "a user's readme"


def test_latex_compiles_with_booktabs_alone(runs_root, tmp_path):
    pdflatex = shutil.which("pdflatex")
    if pdflatex is None:
        pytest.skip("pdflatex is not installed: the LaTeX tables were not compiled")
    out = tmp_path / "lb"
    build_report(runs_root, out, figures_on=False, ci=True)
    tables = sorted(out.glob("*.tex"))
    assert len(tables) == 4
    for t in tables:
        text = t.read_text()
        assert "|" not in text.split(r"\begin{tabular}{")[1].split("}")[0]  # no vertical rules
        body = [line for line in text.splitlines() if not line.startswith("%")]
        assert not any(r"\usepackage" in line for line in body) and "RMSE [m]" in text
        assert text.startswith("% Generated by depthbench report") and r"Needs only \usepackage{booktabs}" in text
    doc = tmp_path / "doc.tex"
    doc.write_text("\\documentclass{article}\n\\usepackage{booktabs}\n\\begin{document}\n"
                   + "".join(f"\\input{{{t}}}\n" for t in tables) + "\\end{document}\n")
    proc = subprocess.run([pdflatex, "-interaction=nonstopmode", "-halt-on-error", doc.name], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-2000:]
    assert (tmp_path / "doc.pdf").read_bytes()[:4] == b"%PDF"
