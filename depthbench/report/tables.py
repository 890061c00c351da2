"""Tables I-III and the scale check, built from run summaries and rendered as LaTeX, Markdown and CSV.

Numbers come from ``summary.json`` only. Runs of identical provenance
(:func:`~depthbench.report.names.provenance_key`: method, ablation, preset, dataset, setting,
train / test sequences, pose and sparse source, config apart from the seed) — seeds of one
configuration — form one row whose value is the mean of their summary means; with one run the
row shows that run's summary numbers exactly. LaTeX and Markdown show 3 decimals (and, with
``ci``, the 95 % interval and the frame count), the CSV the full values, every interval and
``n_frames``. In each data group, the best value of each column at the shown precision is bold
(ties all bold), as in the paper, among rows that are not oracles; marked rows carry a footnote.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from typing import Any

from depthbench.core.runs import DEFAULT_ABLATION, Run
from depthbench.metrics.depth import EIGEN_METRICS, metric_info
from depthbench.metrics.protocol import SCALING_LABELS
from depthbench.report.names import (
    ABLATION_LOSSES,
    ABLATION_MODEL_LABELS,
    GT_POSES_MARK,
    LADDER_RUNG_ORDER,
    MARK_NOTES,
    ORACLE_MARK,
    TEACHER_DEPTH,
    ablation_sort_key,
    data_label,
    data_sort_key,
    gt_supervision_reasons,
    is_ladder,
    method_label,
    method_sort_key,
    oracle_reasons,
    provenance_key,
)

__all__ = ["Entry", "MetricColumn", "TextColumn", "Row", "Table", "group_runs", "comparison_table",
           "ablation_table", "teacher_table", "scale_table", "ladder_table", "ladder_rung",
           "render_latex", "render_markdown", "render_csv",
           "LATEX_PACKAGES"]

DECIMALS = 3
#: The only package the LaTeX tables need (``\checkmark`` falls back to ``\surd`` without amssymb).
LATEX_PACKAGES = ("booktabs",)


# --------------------------------------------------------------------------------------------
# grouping
# --------------------------------------------------------------------------------------------
@dataclass
class Entry:
    """The runs of one configuration on one data setting (usually one run per seed)."""

    method: str
    ablation: str
    dataset: str
    setting: str | None
    data: str
    runs: list[Run] = field(default_factory=list)

    @property
    def primary_scaling(self) -> str:
        return self.runs[0].primary_scaling

    def mean(self, metric: str, scaling: str | None = None) -> float | None:
        """Mean over the runs of their summary mean (runs lacking the evaluation are left out)."""
        s = scaling or self.primary_scaling
        vals = [r.mean(metric, s) for r in self.runs]
        vals = [v for v in vals if v is not None]
        return math.fsum(vals) / len(vals) if vals else None

    def ci95(self, metric: str, scaling: str | None = None) -> tuple[float, float] | None:
        """The 95 % interval of :meth:`mean`: a run's bootstrap interval over its frames; for k
        runs, the interval of the mean of their means assuming independent runs (half-widths
        combined as sqrt(Σ h_i²) / k around the row's value)."""
        s = scaling or self.primary_scaling
        bounds = []
        for r in self.runs:
            ev = r.evaluation(s)
            ci = ((ev or {}).get("metrics", {}).get(metric) or {}).get("ci95")
            if not (isinstance(ci, list) and len(ci) == 2 and all(isinstance(v, (int, float)) for v in ci)):
                return None
            bounds.append((float(ci[0]), float(ci[1])))
        if not bounds:
            return None
        if len(bounds) == 1:
            return bounds[0]
        centre = self.mean(metric, s)
        if centre is None:
            return None
        half = math.sqrt(math.fsum(((hi - lo) / 2) ** 2 for lo, hi in bounds)) / len(bounds)
        return centre - half, centre + half

    def n_frames(self, scaling: str | None = None) -> int:
        """Frames scored, summed over the runs."""
        s = scaling or self.primary_scaling
        return sum(int((r.evaluation(s) or {}).get("n_frames") or 0) for r in self.runs)

    def scale_stats(self, scaling: str = "median") -> dict[str, Any] | None:
        ev = self.runs[0].evaluation(scaling)
        return None if ev is None else ev.get("scale")

    def losses(self) -> dict[str, bool | None]:
        """Which losses were used and whether from scratch: the run's own record, else by ablation."""
        s = self.runs[0].summary
        known = ABLATION_LOSSES.get(self.ablation, {})
        rec = s.get("losses") if isinstance(s.get("losses"), dict) else {}
        out: dict[str, bool | None] = {}
        for k in ("photo", "d", "c"):
            out[k] = bool(rec[k]) if k in rec else known.get(k)
        out["from_scratch"] = bool(s["from_scratch"]) if "from_scratch" in s else known.get("from_scratch")
        return out

    @property
    def label(self) -> str:
        """The method's display name; a teacher run that records ``teacher`` shows it."""
        teacher = self.runs[0].summary.get("teacher")
        if self.method == "teacher-median" and isinstance(teacher, str) and teacher:
            return f"Teacher ({teacher})"
        return method_label(self.method)

    @property
    def display_name(self) -> str:
        """The name of the configuration in every table and figure: :attr:`label`, with the
        ablation unless it is the main one (Table II's model names where it has one)."""
        if self.ablation == DEFAULT_ABLATION:
            return self.label
        return ABLATION_MODEL_LABELS.get(self.ablation, f"{self.label} ({self.ablation})")

    @property
    def oracle_reasons(self) -> list[str]:
        return oracle_reasons(self.runs[0])

    @property
    def gt_supervision_reasons(self) -> list[str]:
        return gt_supervision_reasons(self.runs[0])

    @property
    def oracle(self) -> bool:
        return bool(self.oracle_reasons)

    @property
    def marks(self) -> str:
        """:data:`ORACLE_MARK` and / or :data:`GT_POSES_MARK`, or ""."""
        return (ORACLE_MARK if self.oracle else "") + (GT_POSES_MARK if self.gt_supervision_reasons else "")

    @property
    def run_ids(self) -> list[str]:
        return [r.run_id for r in self.runs]

    @property
    def git_commits(self) -> list[str]:
        return sorted({str(r.summary.get("git_commit") or "unknown") for r in self.runs})

    def provenance(self) -> dict[str, Any]:
        """The CSV's provenance columns."""
        s = self.runs[0].summary
        return {"preset": s.get("preset") or "", "train": " ".join(s.get("train") or []),
                "test": " ".join(s.get("test") or []), "pose_source": s.get("pose_source") or "",
                "sparse_source": s.get("sparse_source") or "", "git_commit": " ".join(self.git_commits),
                "git_dirty": int(any(bool(r.summary.get("git_dirty")) for r in self.runs))}


def group_runs(runs: list[Run]) -> list[Entry]:
    """Runs grouped by provenance (:func:`~depthbench.report.names.provenance_key`), sorted by
    data, method, ablation."""
    groups: dict[tuple, Entry] = {}
    for r in sorted(runs, key=lambda r: r.run_id):
        key = provenance_key(r)
        if key not in groups:
            groups[key] = Entry(r.method, r.ablation, r.dataset, r.setting, data_label(r))
        groups[key].runs.append(r)
    return sorted(groups.values(), key=lambda e: (data_sort_key(e.data), method_sort_key(e.method),
                                                  ablation_sort_key(e.ablation), e.run_ids))


# --------------------------------------------------------------------------------------------
# the table model
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TextColumn:
    key: str
    header_tex: str
    header_md: str


@dataclass(frozen=True)
class MetricColumn:
    key: str
    metric: str
    scaling: str | None  # None: the row's primary scaling
    header_tex: str
    header_md: str
    lower_is_better: bool


@dataclass
class Row:
    group: str
    tex: dict[str, str]
    md: dict[str, str]
    values: dict[str, float | None]
    csv: dict[str, Any]
    ci: dict[str, tuple[float, float] | None] = field(default_factory=dict)
    n_frames: int = 0
    n_runs: int = 1
    marks: str = ""
    oracle: bool = False
    notes: dict[str, list[str]] = field(default_factory=dict)  # mark -> reasons, for the footnotes


@dataclass
class Table:
    name: str
    title: str
    caption: str
    label: str
    text_columns: list[TextColumn]
    metric_columns: list[MetricColumn]
    header_groups: list[tuple[str, list[str]]]  # (title, metric column keys), left to right
    rows: list[Row]
    bold: bool = True
    mark_column: str = "method"  # the text column whose cells carry the marks

    def best(self) -> set[tuple[int, str]]:
        """(row index, column key) of the cells shown bold (oracle rows never are)."""
        out: set[tuple[int, str]] = set()
        if not self.bold:
            return out
        groups: dict[str, list[int]] = {}
        for i, r in enumerate(self.rows):
            if not r.oracle:
                groups.setdefault(r.group, []).append(i)
        for idx in groups.values():
            for col in self.metric_columns:
                shown = [(i, float(_num(self.rows[i].values[col.key]))) for i in idx
                         if self.rows[i].values.get(col.key) is not None]
                if len(shown) < 2:
                    continue
                target = (min if col.lower_is_better else max)(v for _, v in shown)
                out.update((i, col.key) for i, v in shown if v == target)
        return out

    def footnotes(self) -> list[tuple[str, str]]:
        """(mark, text) for every mark its rows carry: what the mark means and each row's reasons."""
        out = []
        for mark in (ORACLE_MARK, GT_POSES_MARK):
            why: dict[str, list[str]] = {}
            for r in self.rows:
                if mark in r.marks:
                    name = r.md.get(self.mark_column, "").rstrip(ORACLE_MARK + GT_POSES_MARK + " ")
                    reasons = why.setdefault(name, [])
                    reasons += [x for x in r.notes.get(mark, []) if x not in reasons]
            if why:
                detail = "; ".join(f"{name}: {', '.join(reasons)}" for name, reasons in why.items())
                note = MARK_NOTES[mark]
                out.append((mark, f"{note[0].upper()}{note[1:]}. {detail}."))
        return out

    @property
    def multi_run(self) -> bool:
        return any(r.n_runs > 1 for r in self.rows)


def _header(m: str) -> tuple[str, str]:
    info = metric_info(m)
    unit = f" [{info.unit}]" if info.unit else ""
    arrow = "↓" if info.lower_is_better else "↑"
    return info.label_tex + unit, f"{info.label_md}{unit} {arrow}"


def _eigen_columns(scaling: str | None = None, suffix: str = "") -> list[MetricColumn]:
    cols = []
    for m in EIGEN_METRICS:
        tex, md = _header(m)
        cols.append(MetricColumn(m + suffix, m, scaling, tex, md, metric_info(m).lower_is_better))
    return cols


def _eigen_groups(cols: list[MetricColumn]) -> list[tuple[str, list[str]]]:
    lower = [c.key for c in cols if c.lower_is_better]
    higher = [c.key for c in cols if not c.lower_is_better]
    return [("Lower is better", lower), ("Higher is better", higher)]


def _identity(e: Entry, scaling: str) -> dict[str, Any]:
    return {"method": e.method, "ablation": e.ablation, "dataset": e.dataset, "setting": e.setting or "",
            "data": e.data, "scaling": scaling}


def _metric_row(e: Entry, group: str, tex: dict, md: dict, cols: list[MetricColumn], extra_csv: dict,
                mark_column: str) -> Row:
    values = {c.key: e.mean(c.metric, c.scaling) for c in cols}
    ci = {c.key: e.ci95(c.metric, c.scaling) for c in cols}
    scaling = e.primary_scaling
    marks = e.marks
    if marks:
        md = {**md, mark_column: f"{md[mark_column]} {marks}"}
        tex = {**tex, mark_column: tex[mark_column] + r"\textsuperscript{" + _tex(marks) + "}"}
    csv_row = {**_identity(e, scaling), **extra_csv, **values}
    for c in cols:
        lo_hi = ci[c.key]
        csv_row[f"{c.key}_ci95_lo"], csv_row[f"{c.key}_ci95_hi"] = lo_hi if lo_hi is not None else (None, None)
    n_frames = e.n_frames()
    csv_row.update({"n_frames": n_frames, "n_runs": len(e.runs), "oracle": int(e.oracle), "marks": marks,
                    "oracle_reasons": "; ".join(e.oracle_reasons),
                    "gt_supervision": "; ".join(e.gt_supervision_reasons), **e.provenance(),
                    "run_ids": " ".join(e.run_ids)})
    notes = {ORACLE_MARK: e.oracle_reasons, GT_POSES_MARK: e.gt_supervision_reasons}
    return Row(group, tex, md, values, csv_row, ci, n_frames, len(e.runs), marks, e.oracle, notes)


def comparison_table(entries: list[Entry]) -> Table:
    """Table I: every method's main configuration (ablation ``full``) on every data setting."""
    cols = _eigen_columns()
    rows = []
    for e in entries:
        if e.ablation != DEFAULT_ABLATION:
            continue
        scaling = SCALING_LABELS.get(e.primary_scaling, e.primary_scaling)
        texts = {"method": e.display_name, "data": e.data, "scaling": scaling}
        rows.append(_metric_row(e, e.data, _tex_all(texts), texts, cols, {}, "method"))
    return Table(
        name="table1_comparison",
        title="Table I: comparison",
        caption="Quantitative comparison. Scaling: metric = prediction used as is; GT median = "
                "per-frame median(gt)/median(pred) scaling.",
        label="tab:comparison",
        text_columns=[TextColumn("method", "Method", "Method"), TextColumn("data", "Data", "Data"),
                      TextColumn("scaling", "Scaling", "Scaling")],
        metric_columns=cols, header_groups=_eigen_groups(cols), rows=rows,
    )


def _check(v: bool | None) -> tuple[str, str]:
    if v is None:
        return "?", "?"
    return (r"\checkmark", "✓") if v else ("", "")


def ablation_table(entries: list[Entry]) -> Table:
    """Table II: the SelfTune ablations (loss check marks, from-scratch variant)."""
    cols = _eigen_columns()
    rows = []
    chosen = [e for e in entries if e.method == "selftune" and e.ablation != TEACHER_DEPTH
              and not is_ladder(e.ablation)]
    chosen.sort(key=lambda e: (data_sort_key(e.data), ablation_sort_key(e.ablation)))
    for e in chosen:
        losses = e.losses()
        model = ABLATION_MODEL_LABELS.get(e.ablation, "SelfTune" if e.ablation in ("photo-only", "no-lc",
                                                                                  DEFAULT_ABLATION)
                                          else f"SelfTune ({e.ablation})")
        tex = {"model": _tex(model), "data": _tex(e.data)}
        md = {"model": model, "data": e.data}
        for k in ("photo", "d", "c", "from_scratch"):
            tex[k], md[k] = _check(losses[k])
        extra = {f"L_{k}" if k != "from_scratch" else k: ("" if losses[k] is None else int(bool(losses[k])))
                 for k in ("photo", "d", "c", "from_scratch")}
        rows.append(_metric_row(e, e.data, tex, md, cols, extra, "model"))
    return Table(
        name="table2_ablation",
        title="Table II: ablation",
        caption="Ablation of SelfTune. SelfTune* trains the student from scratch.",
        label="tab:ablation",
        text_columns=[TextColumn("model", "Model", "Model"), TextColumn("data", "Data", "Data"),
                      TextColumn("photo", "$L_{photo}$", "L_photo"), TextColumn("d", "$L_{d}$", "L_d"),
                      TextColumn("c", "$L_{c}$", "L_c"), TextColumn("from_scratch", "Scratch", "Scratch")],
        metric_columns=cols, header_groups=_eigen_groups(cols), rows=rows, mark_column="model",
    )


def teacher_table(entries: list[Entry]) -> Table:
    """Table III: a depth-space teacher against the inverse-depth one, for settings that have one."""
    cols = _eigen_columns()
    with_depth = {e.data for e in entries if e.ablation == TEACHER_DEPTH}
    order = {("teacher-median", DEFAULT_ABLATION): 0, ("teacher-median", TEACHER_DEPTH): 1,
             ("selftune", DEFAULT_ABLATION): 2, ("selftune", TEACHER_DEPTH): 3}
    labels = {0: ("Teacher", "inverse depth"), 1: ("Teacher", "depth"),
              2: ("SelfTune", "inverse depth"), 3: ("SelfTune", "depth")}
    chosen = [e for e in entries if e.data in with_depth and (e.method, e.ablation) in order]
    chosen.sort(key=lambda e: (data_sort_key(e.data), order[(e.method, e.ablation)]))
    rows = []
    for e in chosen:
        method, space = labels[order[(e.method, e.ablation)]]
        scaling = SCALING_LABELS.get(e.primary_scaling, e.primary_scaling)
        texts = {"method": method, "data": e.data, "space": space, "scaling": scaling}
        rows.append(_metric_row(e, e.data, _tex_all(texts), texts, cols, {"teacher_space": space}, "method"))
    return Table(
        name="table3_teacher",
        title="Table III: pretrained teacher",
        caption="A teacher that predicts depth (LeReS-like) against one that predicts inverse depth "
                "(MiDaS); the teachers alone are median-scaled with GT.",
        label="tab:teacher",
        text_columns=[TextColumn("method", "Method", "Method"), TextColumn("data", "Data", "Data"),
                      TextColumn("space", "Teacher space", "Teacher space"),
                      TextColumn("scaling", "Scaling", "Scaling")],
        metric_columns=cols, header_groups=_eigen_groups(cols), rows=rows,
    )


def _fmt_ratio(stats: dict[str, Any] | None) -> str:
    if not stats or stats.get("mean") is None:
        return ""
    std = stats.get("std")
    return f"{stats['mean']:.3f} ± {std:.3f}" if std is not None else f"{stats['mean']:.3f}"


def scale_table(entries: list[Entry]) -> Table:
    """Unscaled and GT-median-scaled results side by side for every run configuration."""
    picked = ("abs_rel", "rmse", "a1")
    cols = []
    for scaling, suffix in (("none", "@none"), ("median", "@median")):
        for m in picked:
            tex, md = _header(m)
            cols.append(MetricColumn(m + suffix, m, scaling, tex, md, metric_info(m).lower_is_better))
    rows = []
    for e in entries:
        ratio = _fmt_ratio(e.scale_stats("median"))
        texts = {"method": e.label, "variant": e.ablation, "data": e.data, "ratio": ratio}
        stats = e.scale_stats("median") or {}
        rows.append(_metric_row(e, e.data, _tex_all(texts), texts, cols,
                                {"median_ratio_mean": stats.get("mean"), "median_ratio_std": stats.get("std")},
                                "method"))
    return Table(
        name="table4_scale",
        title="Scale check: unscaled vs GT-median-scaled",
        caption="Every run scored as metric (unscaled) and after per-frame GT median scaling; the "
                "gap is the scale error. Ratio: mean ± std of the per-frame median(gt)/median(pred).",
        label="tab:scale",
        text_columns=[TextColumn("method", "Method", "Method"), TextColumn("variant", "Variant", "Variant"),
                      TextColumn("data", "Data", "Data"), TextColumn("ratio", "Ratio", "Median ratio")],
        metric_columns=cols,
        header_groups=[("Unscaled (metric)", [c.key for c in cols[:3]]),
                       ("GT median scaled", [c.key for c in cols[3:]])],
        rows=rows, bold=False,
    )


def ladder_rung(e: Entry) -> str | None:
    """The ladder rung of an entry: the rung its runs record; ``D-release`` for SelfTune's
    ``full`` on data that have a ladder; else None."""
    rung = e.runs[0].summary.get("ladder")
    if isinstance(rung, str) and rung in LADDER_RUNG_ORDER:
        return rung
    if e.method == "selftune" and e.ablation == DEFAULT_ABLATION:
        return "D-release"
    return None


def _network_text(cfg: dict, role: str, frozen: bool) -> str:
    net = (cfg.get(role) or {}) if isinstance(cfg, dict) else {}
    name = str(net.get("network", "?"))
    ckpt = str(net.get("checkpoint") or "")
    text = name if name.startswith("oracle") else (f"{name} ({ckpt})" if ckpt else f"{name} (random init)")
    return f"frozen {text}" if frozen else text


def _limit_text(limit: dict | None) -> str:
    """A photometric limit's ratio, as a bound (≤ / ≥) when the optimum lay beyond the grid."""
    ratio = (limit or {}).get("ratio_limit")
    if not isinstance(ratio, float):
        return ""
    bound = {"upper": "≤ ", "lower": "≥ "}.get((limit or {}).get("at_grid_edge"), "")
    return f"{bound}{ratio:.3f}"


def _ladder_texts(e: Entry) -> dict[str, str]:
    s, cfg = e.runs[0].summary, e.runs[0].config or {}
    losses = s.get("losses") if isinstance(s.get("losses"), dict) else {}
    frozen = bool(s.get("student_frozen"))
    teacher = _network_text(cfg, "teacher", False) if losses.get("d") else "–"
    pose = s.get("pose_source") or ""
    scale = (s.get("pose_scale_vs_gt") or {}).get("scale")
    scale_train = (s.get("pose_scale_vs_gt_train") or {}).get("scale")

    quality = (s.get("teacher_quality") or {}).get("abs_rel")
    return {"rung": ladder_rung(e) or "reference", "student": _network_text(cfg, "student", frozen)
            if e.method == "selftune" else e.display_name, "teacher": teacher,
            "poses": pose + (" (GT)" if pose == "gt" else ""),
            "pose_scale": f"{scale:.3f}" if isinstance(scale, float) else "",
            "pose_scale_train": f"{scale_train:.3f}" if isinstance(scale_train, float) else "",
            "limit": _limit_text(s.get("scale_limit")),
            "limit_train": _limit_text(s.get("scale_limit_train")),
            "teacher_abs_rel": f"{quality:.3f}" if isinstance(quality, float) else "",
            "ratio": _fmt_ratio(e.scale_stats("median"))}


def ladder_table(entries: list[Entry]) -> Table:
    """Table V: the scale-recovery ladder, per data setting that has one (rungs A-D, SelfTune
    ``full`` as D with the release teacher, Monodepth2 as the reference row)."""
    cols = []
    for m, scaling, suffix in (("abs_rel", "none", "@none"), ("rmse", "none", "@none"), ("a1", "none", "@none"),
                               ("abs_rel", "median", "@median")):
        tex, md = _header(m)
        cols.append(MetricColumn(m + suffix, m, scaling, tex, md, metric_info(m).lower_is_better))
    with_ladder = {e.data for e in entries if is_ladder(e.ablation)}
    chosen = [e for e in entries if e.data in with_ladder and (ladder_rung(e) is not None or
                                                               (e.method == "monodepth2"
                                                                and e.ablation == DEFAULT_ABLATION))]
    order = {r: i for i, r in enumerate(LADDER_RUNG_ORDER)}
    chosen.sort(key=lambda e: (data_sort_key(e.data), order.get(ladder_rung(e) or "", len(order))))
    rows = []
    for e in chosen:
        texts = {"data": e.data, **_ladder_texts(e)}
        stats = e.scale_stats("median") or {}
        extra = {"rung": texts["rung"], "median_ratio_mean": stats.get("mean"), "median_ratio_std": stats.get("std"),
                 "median_ratio_std_rel": stats.get("std_rel"), "pose_scale_vs_gt": texts["pose_scale"],
                 "pose_scale_vs_gt_train": texts["pose_scale_train"],
                 "ratio_limit": texts["limit"], "ratio_limit_train": texts["limit_train"],
                 "teacher_abs_rel": texts["teacher_abs_rel"]}
        rows.append(_metric_row(e, e.data, _tex_all(texts), texts, cols, extra, "student"))
    text = [("rung", "Rung"), ("student", "Student"), ("teacher", "Teacher"), ("poses", "Poses"),
            ("pose_scale", "Pose scale"), ("pose_scale_train", "Pose scale (train)"), ("limit", "Limit"),
            ("limit_train", "Limit (train)"),
            ("teacher_abs_rel", "Teacher AbsRel"),
            ("ratio", "Median ratio")]
    return Table(
        name="table5_ladder",
        title="Table V: scale-recovery ladder",
        caption="Where the metric scale is lost. A-C train only the metric head (frozen student); D trains the "
                "student with an oracle or the release teacher. Pose scale: the pose source's translation "
                "length / GT's on the test (train) sequences; the head learns on the training ones. Limit: "
                "median ratio at the photometric loss's optimum over scales of GT depth "
                "on the test (train) sequences: the best the data and poses allow. Teacher AbsRel: lsq-inv aligned, "
                "on the test frames. "
                "Median ratio: per-frame median(gt)/median(pred), mean ± std, unscaled prediction.",
        label="tab:ladder",
        text_columns=[TextColumn("data", "Data", "Data")] + [TextColumn(k, _tex(v), v) for k, v in text],
        metric_columns=cols,
        header_groups=[("Unscaled (metric)", [c.key for c in cols[:3]]), ("GT median", [cols[3].key])],
        rows=rows, bold=False, mark_column="student",
    )


# --------------------------------------------------------------------------------------------
# rendering
# --------------------------------------------------------------------------------------------
_TEX_ESCAPES = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
                "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
                "±": r"$\pm$", ORACLE_MARK: r"\dag{}", GT_POSES_MARK: r"\ddag{}"}


def _tex(text: str) -> str:
    return "".join(_TEX_ESCAPES.get(c, c) for c in str(text))


def _tex_all(texts: dict[str, str]) -> dict[str, str]:
    return {k: _tex(v) for k, v in texts.items()}


def _num(v: float | None) -> str:
    return "--" if v is None else f"{v:.{DECIMALS}f}"


def _ci_text(ci: tuple[float, float] | None) -> str:
    return "" if ci is None else f"[{ci[0]:.{DECIMALS}f}, {ci[1]:.{DECIMALS}f}]"


def _extra_text_columns(table: Table, ci: bool) -> list[tuple[str, str, str]]:
    """(key, LaTeX header, Markdown header) of the count columns shown after the text columns."""
    cols = []
    if table.multi_run:
        cols.append(("n_runs", "Runs", "Runs"))
    if ci:
        cols.append(("n_frames", "Frames", "Frames"))
    return cols


def render_latex(table: Table, *, ci: bool = False) -> str:
    """A booktabs table laid out like the paper's: no vertical rules, units in the headers,
    marks explained below it; it compiles with ``\\usepackage{booktabs}`` alone.

    Args:
        ci: show each value's 95 % interval and the frame count.
    """
    best = table.best()
    extra = _extra_text_columns(table, ci)
    n_text = len(table.text_columns) + len(extra)
    order = [k for _, keys in table.header_groups for k in keys]
    ncols = n_text + len(order)
    spec = "l" * n_text + "c" * len(order)
    lines = [
        "% Generated by depthbench report from run summaries; do not edit by hand.",
        "% Needs only \\usepackage{booktabs}. With graphicx loaded, a table wider than the column is",
        "% scaled down to fit; \\checkmark is amssymb's when loaded, else \\surd.",
        r"\begin{table}[t]",
        r"\centering",
        r"\providecommand{\checkmark}{\ensuremath{\surd}}",
        r"\small",
        r"\setlength{\tabcolsep}{3pt}",
        rf"\caption{{{_tex(table.caption)}}}",
        rf"\label{{{table.label}}}",
        r"\setbox0=\hbox{%",
        rf"\begin{{tabular}}{{{spec}}}",
        r"\toprule",
    ]
    head1, rules, start = [""] * n_text, [], n_text + 1
    for title, keys in table.header_groups:
        head1.append(rf"\multicolumn{{{len(keys)}}}{{c}}{{{title}}}")
        rules.append(rf"\cmidrule(lr){{{start}-{start + len(keys) - 1}}}")
        start += len(keys)
    lines.append(" & ".join(head1) + r" \\")
    lines.append(" ".join(rules))
    by_key = {c.key: c for c in table.metric_columns}
    head2 = [c.header_tex for c in table.text_columns] + [h for _, h, _ in extra] + \
        [by_key[k].header_tex for k in order]
    lines.append(" & ".join(head2) + r" \\")
    lines.append(r"\midrule")
    previous = None
    for i, row in enumerate(table.rows):
        if previous is not None and row.group != previous:
            lines.append(r"\midrule")
        previous = row.group
        cells = [row.tex.get(c.key, "") for c in table.text_columns]
        cells += [str(row.n_runs if key == "n_runs" else row.n_frames) for key, _, _ in extra]
        for k in order:
            s = _num(row.values.get(k))
            s = rf"\textbf{{{s}}}" if (i, k) in best else s
            if ci and row.ci.get(k) is not None:
                s += r" {\scriptsize " + _ci_text(row.ci[k]) + "}"
            cells.append(s)
        lines.append(" & ".join(cells) + r" \\")
    if not table.rows:
        lines.append(rf"\multicolumn{{{ncols}}}{{c}}{{no runs}} \\")
    lines += [r"\bottomrule", r"\end{tabular}}%",
              r"\ifdim\wd0>\linewidth\ifdefined\resizebox\setbox0=\hbox{\resizebox{\linewidth}{!}{\box0}}\fi\fi",
              r"\leavevmode\box0\par"]
    notes = table.footnotes()
    if notes or ci:
        lines.append(r"\par\smallskip")
        lines.append(r"{\footnotesize")
        for mark, text in notes:
            lines.append(_tex(mark) + " " + _tex(text) + r"\par")
        if ci:
            lines.append(r"Brackets: 95\,\% bootstrap interval over frames.\par")
        lines.append("}")
    lines += [r"\end{table}", ""]
    return "\n".join(lines)


def render_markdown(table: Table, *, ci: bool = False) -> str:
    """A GitHub-flavoured Markdown table; bold marks the best per data group, marks are explained
    below it.

    Args:
        ci: show each value's 95 % interval and the frame count.
    """
    best = table.best()
    extra = _extra_text_columns(table, ci)
    by_key = {c.key: c for c in table.metric_columns}
    order = [k for _, keys in table.header_groups for k in keys]
    head = [c.header_md for c in table.text_columns] + [h for _, _, h in extra]
    multi = len({c.scaling for c in table.metric_columns}) > 1
    for title, keys in table.header_groups:
        for k in keys:
            head.append(f"{by_key[k].header_md} ({title.split(' (')[0]})" if multi else by_key[k].header_md)
    lines = [f"### {table.title}", "", table.caption, ""]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "|".join([":--"] * len(table.text_columns) + ["--:"] * (len(extra) + len(order))) + "|")
    for i, row in enumerate(table.rows):
        cells = [row.md.get(c.key, "") for c in table.text_columns]
        cells += [str(row.n_runs if key == "n_runs" else row.n_frames) for key, _, _ in extra]
        for k in order:
            v = row.values.get(k)
            s = "–" if v is None else f"{v:.{DECIMALS}f}"
            s = f"**{s}**" if (i, k) in best else s
            if ci and row.ci.get(k) is not None:
                s += " " + _ci_text(row.ci[k])
            cells.append(s)
        lines.append("| " + " | ".join(cells) + " |")
    if not table.rows:
        lines.append("| " + " | ".join(["no runs"] + [""] * (len(head) - 1)) + " |")
    lines.append("")
    notes = table.footnotes()
    for mark, text in notes:
        lines.append(f"{mark} {text}  ")
    if ci:
        lines.append("Brackets: 95 % bootstrap interval over frames.  ")
    if notes or ci:
        lines.append("")
    return "\n".join(lines)


def render_csv(table: Table) -> str:
    """Full-precision values (shortest round-trip text), every 95 % interval, ``n_frames``, the
    marks, each row's identity, provenance and run ids."""
    best = table.best()
    columns: list[str] = []
    for r in table.rows:
        for k in r.csv:
            if k not in columns:
                columns.append(k)
    columns.append("best")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for i, r in enumerate(table.rows):
        marks = " ".join(c.key for c in table.metric_columns if (i, c.key) in best)
        out = []
        for c in columns:
            v = marks if c == "best" else r.csv.get(c)
            out.append("" if v is None else repr(v) if isinstance(v, float) else str(v))
        w.writerow(out)
    return buf.getvalue()
