"""Table V (the scale-recovery ladder) and its figure, from hand-made run directories."""

from __future__ import annotations

from depthbench.core.runs import RunWriter, read_runs
from depthbench.report.build import build_report
from depthbench.report.tables import group_runs, ladder_table, render_markdown
from tests.report.conftest import make_evaluation, metric_values

# (ablation, rung, student network, frozen, teacher network or None, pose source, rmse base, quality)
LADDER = [
    ("ladder-C", "C", "tiny", True, None, "vins", 0.30, None),
    ("ladder-A", "A", "oracle:sigma=0", True, None, "gt", 0.02, None),
    ("ladder-B", "B", "oracle:sigma=0", True, None, "vins", 0.05, None),
    ("ladder-D-oracle0.1", "D-oracle0.1", "tiny", False, "oracle:sigma=0.1", "vins", 0.15, 0.09),
    ("ladder-D-oracle0", "D-oracle0", "tiny", False, "oracle:sigma=0", "vins", 0.12, 0.0),
    ("full", None, "tiny", False, "teacher_large", "vins", 0.20, 0.17),
]


def _write(root):
    for k, (ablation, rung, student, frozen, teacher, poses, base, quality) in enumerate(LADDER):
        run_dir = root / f"{k:02d}_{ablation}"
        with RunWriter(run_dir) as wr:
            wr.write_config({"method": "selftune", "ablation": ablation,
                             "student": {"network": student, "checkpoint": "" if "oracle" in student
                                         else "release:student"},
                             "teacher": {"network": teacher or "teacher_large", "checkpoint": ""}})
            evals = {"none": make_evaluation("none", metric_values(base)),
                     "median": make_evaluation("median", metric_values(base * 0.9), ratio=(1.0 + base, base / 2))}
            extra = {"losses": {"photo": True, "d": teacher is not None, "c": False}, "student_frozen": frozen,
                     "pose_source": poses, "trains": True, "metric_pose_sources": ["vins"],
                     "pose_scale_vs_gt": None if poses == "gt" else {"scale": 1.016}}
            if rung:
                extra["ladder"] = rung
            if quality is not None:
                extra["teacher_quality"] = {"abs_rel": quality}
            if rung in ("A", "B"):
                extra["scale_limit"] = {"ratio_limit": 0.983, "at_grid_edge": "upper" if rung == "B" else None}
            wr.write_summary(method="selftune", dataset="euroc", ablation=ablation, seed=0, primary_scaling="none",
                             evaluations=evals, extra=extra)
    with RunWriter(root / "md2") as wr:
        wr.write_config({"method": "monodepth2", "ablation": "full"})
        wr.write_summary(method="monodepth2", dataset="euroc", seed=0, primary_scaling="none",
                         evaluations={"none": make_evaluation("none", metric_values(0.25)),
                                      "median": make_evaluation("median", metric_values(0.2), ratio=(0.8, 0.1))},
                         extra={"pose_source": "vins", "trains": True})
    return root


def test_ladder_table_orders_rungs_marks_oracles_and_shows_the_limits(tmp_path):
    runs, _ = read_runs(_write(tmp_path / "runs"))
    table = ladder_table(group_runs(runs))
    rungs = [r.csv["rung"] for r in table.rows]
    assert rungs == ["A", "B", "C", "D-oracle0", "D-oracle0.1", "D-release", "reference"]
    by_rung = {r.csv["rung"]: r for r in table.rows}
    for rung in ("A", "B", "D-oracle0", "D-oracle0.1"):
        assert by_rung[rung].oracle, rung  # oracle networks: marked, never bold
    assert not by_rung["C"].oracle and not by_rung["D-release"].oracle
    assert table.best() == set()  # a diagnostic table: no bold
    a = by_rung["A"]
    assert a.md["student"].startswith("frozen oracle:sigma=0") and a.md["poses"] == "gt (GT)"
    assert a.md["limit"] == "0.983" and a.md["pose_scale"] == ""
    assert by_rung["B"].md["limit"] == "≤ 0.983"  # the optimum lay beyond the scale grid: only a bound
    assert by_rung["B"].md["pose_scale"] == "1.016"
    assert by_rung["D-oracle0.1"].md["teacher"] == "oracle:sigma=0.1"
    assert by_rung["D-oracle0.1"].md["teacher_abs_rel"] == "0.090"
    assert by_rung["C"].md["student"] == "frozen tiny (release:student)" and by_rung["C"].md["teacher"] == "–"
    assert by_rung["reference"].md["student"] == "Monodepth2"
    assert a.values["rmse@none"] == 4 * 0.02 and a.md["ratio"] == "1.020 ± 0.010"
    md = render_markdown(table)
    assert "Table V" in md and "†" in md


def test_report_writes_table_v_and_the_ladder_figure_and_keeps_rungs_out_of_table_ii(tmp_path):
    root = _write(tmp_path / "runs")
    result = build_report(root, tmp_path / "out")
    assert "table5_ladder.md" in result.files and "figures/ladder_euroc.png" in result.files
    table2 = (tmp_path / "out" / "table2_ablation.md").read_text()
    assert "ladder" not in table2 and "oracle" not in table2
    csv = (tmp_path / "out" / "table5_ladder.csv").read_text().splitlines()
    assert csv[0].startswith("method,") and "rung" in csv[0] and len(csv) == 1 + 7


def test_the_reports_rung_order_names_every_rung_of_the_ladder():
    # a rung missing from the report's order would leave its runs out of Table V silently
    from depthbench.methods.ladder import RUNGS
    from depthbench.report.names import LADDER_RUNG_ORDER

    assert LADDER_RUNG_ORDER == (*RUNGS, "D-release")
