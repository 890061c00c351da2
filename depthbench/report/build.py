"""``depthbench report``: regenerate every table and figure from run directories alone.

The report is built beside its final folder (``<out>.partial``) and swapped in whole, so the
folder never mixes files of two reports; it holds ``manifest.json`` (inputs, provenance warnings,
outputs and their checksums) and ``README.md``. Same runs, same bytes: nothing depends on the
clock, the machine or the order of directory listings.

An output folder is never destroyed by accident (:func:`check_out_dir`): a folder holding a
report of another run set, files the report did not write, or files edited since, is refused
unless ``force``; even then, files the report did not write are kept (and never overwritten).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from depthbench.core.errors import InputError
from depthbench.core.io import partial_name, replace_dir, write_text_atomic
from depthbench.core.runs import DEFAULT_ABLATION, Run, machine_kind, read_runs
from depthbench.report import figures
from depthbench.report.names import TEACHER_DEPTH, is_ladder, slug
from depthbench.report.tables import (
    Entry,
    Table,
    ablation_table,
    comparison_table,
    group_runs,
    ladder_table,
    render_csv,
    render_latex,
    render_markdown,
    scale_table,
    teacher_table,
)

__all__ = ["ReportResult", "build_report", "check_out_dir", "provenance_warnings", "MANIFEST"]

MANIFEST = "manifest.json"


@dataclass
class ReportResult:
    out_dir: Path
    tables: dict[str, Table] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    runs: list[str] = field(default_factory=list)
    incomplete: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    kept: list[str] = field(default_factory=list)  # files in the folder the report did not write
    unscored: list[str] = field(default_factory=list)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _files_under(folder: Path) -> list[str]:
    """Files (and empty folders, with a trailing /) under ``folder``, relative, sorted."""
    out = []
    for root, dirs, files in os.walk(folder):
        rel = Path(root).relative_to(folder)
        out += [str(rel / f) if str(rel) != "." else f for f in files]
        if not dirs and not files and Path(root) != folder:
            out.append(str(rel) + "/")
    return sorted(out)


def check_out_dir(out: Path, run_ids: list[str], *, force: bool = False) -> list[str]:
    """Check that writing a report of ``run_ids`` into ``out`` destroys nothing unintended.

    Refused (an :class:`InputError` naming the folder) unless ``force``: a folder holding a report
    of another run set, files the report did not write, or report files edited since. With
    ``force`` those files the report did not write are kept.

    Returns:
        the files under ``out`` the report did not write (kept in place by :func:`build_report`).
    """
    if not out.exists():
        return []
    if not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    present = _files_under(out)
    manifest = None
    if (out / MANIFEST).is_file():
        try:
            manifest = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError):
            manifest = None
        if not (isinstance(manifest, dict) and manifest.get("generated_by") == "depthbench report"
                and isinstance(manifest.get("files"), dict) and isinstance(manifest.get("runs"), list)):
            raise InputError(out / MANIFEST, "is not a manifest written by depthbench report; choose another folder")
    ours = {} if manifest is None else dict(manifest["files"])
    foreign = [f for f in present if f not in ours and f != MANIFEST]
    if not force:
        if manifest is not None:
            old = sorted(str(r.get("run_id")) for r in manifest["runs"] if isinstance(r, dict))
            new = sorted(run_ids)
            if old != new:
                gone, added = sorted(set(old) - set(new)), sorted(set(new) - set(old))
                detail = "; ".join(p for p in (f"not in this one: {_few(gone)}" if gone else "",
                                               f"new here: {_few(added)}" if added else "") if p)
                raise InputError(out, f"holds the report of another run set ({len(old)} runs; {detail}); "
                                      "--force replaces it, or choose another --out")
            edited = [f for f, sha in ours.items() if (out / f).is_file() and _sha256(out / f) != sha]
            if edited:
                raise InputError(out / edited[0], f"was edited after depthbench report wrote it ({len(edited)} "
                                                  "file(s)); --force replaces them")
        if foreign:
            raise InputError(out, f"holds {len(foreign)} file(s) depthbench report did not write "
                                  f"({_few(foreign)}); choose an empty or new folder, or --force to write "
                                  "beside them (they are kept)")
    return foreign


def _few(names: list[str], n: int = 3) -> str:
    return ", ".join(names[:n]) + (f" and {len(names) - n} more" if len(names) > n else "")


def provenance_warnings(runs: list[Run]) -> tuple[list[str], dict]:
    """Warning lines (runs of several commits or machine kinds, a modified working tree) and the
    manifest's ``provenance`` field (run ids by commit and by machine kind)."""
    commits: dict[str, list[str]] = {}
    machines: dict[str, list[str]] = {}
    for r in sorted(runs, key=lambda r: r.run_id):
        commits.setdefault(str(r.summary.get("git_commit") or "unknown"), []).append(r.run_id)
        machines.setdefault(machine_kind(r.summary), []).append(r.run_id)
    dirty = sorted(r.run_id for r in runs if r.summary.get("git_dirty"))
    warnings = []
    if len(commits) > 1:
        warnings.append(f"the runs come from {len(commits)} source versions: "
                        + ", ".join(f"{c[:12]} ({len(ids)} run(s))" for c, ids in sorted(commits.items())))
    if len(machines) > 1:
        warnings.append(f"the runs come from {len(machines)} machine kinds (their last digits can differ): "
                        + "; ".join(f"{m} ({len(ids)} run(s))" for m, ids in sorted(machines.items())))
    if dirty:
        warnings.append(f"{len(dirty)} run(s) were made from a modified working tree (git_dirty): {_few(dirty)}")
    return warnings, {"git_commits": commits, "machines": machines, "dirty_runs": dirty, "warnings": warnings}


def build_report(runs_dir: str | os.PathLike, out_dir: str | os.PathLike, *, figures_on: bool = True,
                 ci: bool = False, force: bool = False) -> ReportResult:
    """Read every complete run under ``runs_dir`` and write the leaderboards to ``out_dir``.

    Args:
        ci: Markdown and LaTeX show each value's 95 % interval and the frame count (the CSV
            always has them).
        force: replace a report of another run set, or write beside files the report did not
            write (which are kept); see :func:`check_out_dir`.
    Returns:
        what was written (paths relative to ``out_dir``), which run folders were skipped as
        incomplete (``.partial`` or without summary.json), provenance warnings.
    """
    runs_dir, out = Path(runs_dir), Path(out_dir)
    runs, incomplete = read_runs(runs_dir)
    unscored = [r.run_id for r in runs if not r.summary["evaluations"]]  # trained on data without GT depth
    runs = [r for r in runs if r.summary["evaluations"]]
    run_ids = [r.run_id for r in runs]
    duplicates = [i for i, n in Counter(run_ids).items() if n > 1]
    if duplicates:
        raise InputError(runs_dir, f"two run folders record the same run_id {duplicates[0]!r}")
    foreign = check_out_dir(out, run_ids, force=force)
    entries = group_runs(runs)
    warnings, provenance = provenance_warnings(runs)
    result = ReportResult(out, runs=sorted(run_ids), incomplete=[p.name for p in incomplete], warnings=warnings,
                          kept=foreign, unscored=unscored)
    tables = [comparison_table(entries), ablation_table(entries), teacher_table(entries), scale_table(entries),
              ladder_table(entries)]
    tmp = partial_name(out)
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        written: list[Path] = []
        for t in tables:
            if not t.rows:
                continue
            result.tables[t.name] = t
            for ext, text in (("tex", render_latex(t, ci=ci)), ("md", render_markdown(t, ci=ci)),
                              ("csv", render_csv(t))):
                p = tmp / f"{t.name}.{ext}"
                write_text_atomic(p, text)
                written.append(p)
        if figures_on:
            written += _figures(entries, tmp / "figures")
        rel = sorted(str(p.relative_to(tmp)) for p in written)
        write_text_atomic(tmp / "README.md", _readme(result, rel, ci))
        clash = sorted(set(foreign) & {*rel, "README.md", MANIFEST})
        if clash:
            raise InputError(out / clash[0], "was not written by depthbench report and would be overwritten; "
                                             "move it away")
        manifest = {
            "generated_by": "depthbench report",
            "runs": [{"run_id": r.run_id, "method": r.method, "ablation": r.ablation, "dataset": r.dataset,
                      "setting": r.setting, "seed": r.seed, "preset": r.summary.get("preset"),
                      "git_commit": r.summary.get("git_commit"), "git_dirty": r.summary.get("git_dirty")}
                     for r in sorted(runs, key=lambda r: r.run_id)],
            "incomplete_runs": result.incomplete,
            "provenance": provenance,
            "ci": ci,
            "files": {f: _sha256(tmp / f) for f in [*rel, "README.md"]},
        }
        write_text_atomic(tmp / MANIFEST, json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        result.files = [*rel, "README.md", MANIFEST]
        _install(tmp, out, foreign)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return result


def _install(tmp: Path, out: Path, foreign: list[str]) -> None:
    """Swap the new report into ``out``; files the report did not write move over with it."""
    for f in foreign:
        target = tmp / f.rstrip("/")
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(out / f.rstrip("/"), target)
    replace_dir(tmp, out)


def _by_data(entries: list[Entry]) -> dict[str, list[Entry]]:
    out: dict[str, list[Entry]] = {}
    for e in entries:
        out.setdefault(e.data, []).append(e)
    return out


def _figures(entries: list[Entry], folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    colors = figures.method_colors(entries)
    written: list[Path] = []
    for data, group in _by_data(entries).items():
        main = [e for e in group if e.ablation == DEFAULT_ABLATION]
        selftune = [e for e in group if e.method == "selftune" and e.ablation != TEACHER_DEPTH
                    and not is_ladder(e.ablation)]
        name = slug(data)
        written += figures.qualitative_grid(main, folder / f"qualitative_{name}", colors=colors,
                                            depth_range=figures.depth_range_m(group))
        written += figures.training_curves(selftune or [e for e in group if e.runs[0].curves()],
                                           folder / f"curves_{name}", colors=colors)
        written += figures.error_vs_depth(main, folder / f"error_vs_depth_{name}", colors=colors)
        # the paper's Fig. 5 shows the proposed method's cloud: SelfTune's where there is one
        for e in [e for e in main if e.method == "selftune"] or main[:1]:
            written += figures.cloud_for_run(e.runs[0], folder / f"cloud_{slug(e.runs[0].run_id)}")
        if any(is_ladder(e.ablation) for e in group):
            written += figures.ladder_figure(group, folder / f"ladder_{name}")
    return written


def _readme(result: ReportResult, files: list[str], ci: bool) -> str:
    lines = ["# Leaderboards", "",
             "Generated by `depthbench report` from run directories alone; regenerate rather than edit.", ""]
    for w in result.warnings:
        lines.append(f"**Warning:** {w}.  ")
    if result.warnings:
        lines.append("")
    for t in result.tables.values():
        lines.append(render_markdown(t, ci=ci))
    figs = [f for f in files if f.startswith("figures/") and f.endswith(".png")]
    if figs:
        lines += ["### Figures", ""] + [f"- [{f}]({f})" for f in figs] + [""]
    lines += ["### Runs", "", f"{len(result.runs)} complete run(s): " + (", ".join(result.runs) or "none") + "."]
    if result.incomplete:
        lines.append(f"Skipped {len(result.incomplete)} incomplete run folder(s) (unfinished or no summary.json): "
                     + ", ".join(result.incomplete) + ".")
    if result.unscored:
        lines.append(f"Skipped {len(result.unscored)} unscored run(s) (their test data have no GT depth): "
                     + ", ".join(result.unscored) + ".")
    lines.append("")
    return "\n".join(lines)
