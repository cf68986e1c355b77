"""Assemble the report: run every section, write ``report.html`` and ``report_tables/*.csv``."""
from __future__ import annotations

import datetime as _dt
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from kgvision.errors import UserError

from ._artifacts import ArtifactError, Artifacts
from ._html import CSS, Doc, esc, note
from .sections import SECTIONS, Ctx, Missing


@dataclass
class SectionResult:
    anchor: str
    title: str
    status: str                     # "ok", "partial", "missing", "error"
    html: str
    subsections: list = field(default_factory=list)
    missing: list = field(default_factory=list)   # artifacts looked for and not found
    problems: list = field(default_factory=list)  # unreadable artifacts, one message each


@dataclass
class Report:
    out_dir: Path
    html: str
    tables: dict                    # slug -> DataFrame (written to report_tables/<slug>.csv)
    sections: list                  # SectionResult, in report order

    @property
    def problems(self) -> list[str]:
        return [p for s in self.sections for p in s.problems]

    @property
    def missing_sections(self) -> list[str]:
        return [s.title for s in self.sections if s.status == "missing"]


def build_report(out_dir, *, title: str = "kgcal calibration report") -> Report:
    """Read the artifacts of ``out_dir`` and build the report (nothing is written).

    Sections whose artifacts are all absent are listed as missing; an unreadable artifact
    gives a message naming it in place of what needed it.
    """
    root = Path(out_dir)
    if not root.is_dir():
        raise UserError(f"{root}: not a folder (expected the output folder of kg measure, "
                        "calibrate, compare or diagnose)")
    art = Artifacts(root)
    doc = Doc()
    results: list[SectionResult] = []
    for anchor, stitle, fn in SECTIONS:
        ctx = Ctx(art, doc)
        try:
            body = fn(ctx)
            status = "partial" if ctx.absent or ctx.problems else "ok"
            results.append(SectionResult(anchor, stitle, status, body, ctx.sub, ctx.absent,
                                         ctx.problems))
        except Missing as m:
            body = note(f"Not in this folder: {', '.join(f'<code>{esc(f)}</code>' for f in m.files)}"
                        + (f" (written by <code>{esc(m.producer)}</code>)." if m.producer else "."),
                        "missing")
            results.append(SectionResult(anchor, stitle, "missing", body, [], m.files))
        except ArtifactError as exc:
            body = note(f"Could not read <code>{esc(exc.rel)}</code>: {esc(exc.message)}", "error")
            results.append(SectionResult(anchor, stitle, "error", body, ctx.sub, ctx.absent,
                                         ctx.problems + [str(exc)]))
        except Exception as exc:  # a bug of ours must not cost the user the whole report
            msg = f"{stitle}: the section could not be drawn ({type(exc).__name__}: {exc})"
            body = note(esc(msg) + ". This is a kgcal bug; the traceback is below.", "error") \
                + f"<pre>{esc(traceback.format_exc(limit=4))}</pre>"
            results.append(SectionResult(anchor, stitle, "error", body, ctx.sub, ctx.absent,
                                         ctx.problems + [msg]))
    html = _page(root, title, results)
    return Report(root, html, doc.tables, results)


def write_report(out_dir) -> Path:
    """Write ``OUT/report.html`` and ``OUT/report_tables/*.csv``; return the report's path.

    For ``kg calibrate/compare/diagnose/demo`` to call at their end; never fails on a missing
    artifact (see ``build_report``).
    """
    return save_report(build_report(out_dir))


def save_report(rep: Report) -> Path:
    """Write a built report and its tables into its folder; return the report's path."""
    tdir = rep.out_dir / "report_tables"
    path = rep.out_dir / "report.html"
    try:
        tdir.mkdir(exist_ok=True)
        for old in tdir.glob("*.csv"):
            if old.stem not in rep.tables:
                old.unlink()
        for slug, df in rep.tables.items():
            df.to_csv(tdir / f"{slug}.csv", index=False)
        tmp = path.with_suffix(".html.tmp")
        tmp.write_text(rep.html, encoding="utf-8")
        tmp.replace(path)
    except OSError as exc:
        raise UserError(f"{path}: cannot write the report ({exc.strerror or exc})") from None
    return path


_STATUS_WORDS = {"ok": "complete", "partial": "partial", "missing": "missing",
                 "error": "unreadable file"}


def _page(root: Path, title: str, results: list[SectionResult]) -> str:
    from pipelines import __version__

    now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    toc = []
    for i, r in enumerate(results, 1):
        tag = "" if r.status == "ok" else \
            f' <span class="tag {"error" if r.status == "error" else "missing"}">' \
            f"{_STATUS_WORDS[r.status]}</span>"
        sub = ""
        if r.subsections:
            sub = "<ol>" + "".join(f'<li><a href="#{esc(a)}">{esc(t)}</a></li>'
                                   for a, t in r.subsections) + "</ol>"
        toc.append(f'<li><a href="#{r.anchor}">{esc(r.title)}</a>{tag}{sub}</li>')
    status_rows = "".join(
        f'<tr><td class="t">{esc(r.title)}</td><td class="t">{_STATUS_WORDS[r.status]}</td>'
        f'<td class="t">{esc(", ".join(r.missing)) or "–"}</td>'
        f'<td class="t">{esc("; ".join(r.problems)) or "–"}</td></tr>' for r in results)
    missing = [r.title for r in results if r.status == "missing"]
    summary = (f"<p>{len(results) - len(missing)} of {len(results)} sections have their "
               "artifacts in this folder"
               + (f"; missing: {esc(', '.join(missing))}." if missing else ".") + "</p>")
    body = "".join(
        f'<section class="part" id="{r.anchor}"><h2>{i}. {esc(r.title)}</h2>{r.html}</section>'
        for i, r in enumerate(results, 1))
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{esc(title)}: {esc(root.name)}</title>
<style>{CSS}</style></head>
<body>
<header><h1>{esc(title)}</h1>
<p class="meta">Folder <code>{esc(root.resolve())}</code> · kgcal {esc(__version__)} ·
written {esc(now)} · tables as CSV in <code>report_tables/</code></p></header>
<nav class="toc" id="contents"><h2>Contents</h2><ol>{''.join(toc)}</ol></nav>
<div id="status">{summary}
<div class="tablewrap"><table class="status"><thead><tr><th class="t">section</th>
<th class="t">status</th><th class="t">not found</th><th class="t">unreadable</th></tr></thead>
<tbody>{status_rows}</tbody></table></div></div>
{body}
</body></html>
"""
