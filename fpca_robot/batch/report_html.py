"""The batch report as one self-contained HTML file.

Summary, pass rate per check, histograms of the key values (matplotlib PNGs inlined as
base64), the worst clips, and a table of every clip that sorts on a click of a heading
and filters by text and status, in plain JavaScript (no library, nothing fetched).
"""

from __future__ import annotations

import base64
import html
import io
import math
import os
from typing import Any

from fpca_robot.batch.report_data import HISTOGRAMS, TABLE_COLUMNS, ReportData, load_report

__all__ = ["render_html", "write_report"]

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:24px;color:#222;
max-width:1400px}
h1{font-size:1.5em;margin-bottom:4px}h2{font-size:1.15em;margin-top:28px;
border-bottom:1px solid #ddd;padding-bottom:4px}
.cards{display:flex;gap:12px;flex-wrap:wrap}.card{border:1px solid #ddd;border-radius:6px;
padding:8px 14px;min-width:90px}.card b{display:block;font-size:1.5em}
.passed{color:#1a7f37}.failed{color:#cf222e}.error{color:#9a6700}
table{border-collapse:collapse;font-size:13px}th,td{padding:3px 8px;border-bottom:1px solid
#eee;text-align:left;vertical-align:top}td.num{text-align:right;font-variant-numeric:
tabular-nums}#clips th{cursor:pointer;user-select:none;background:#f6f8fa;position:sticky;
top:0}#clips th[aria-sort=ascending]::after{content:" \\25B2"}
#clips th[aria-sort=descending]::after{content:" \\25BC"}
.bar{display:inline-block;height:10px;background:#1a7f37;vertical-align:middle}
.barbg{display:inline-block;width:160px;height:10px;background:#f1c0c0;margin-right:6px}
.hists{display:flex;flex-wrap:wrap;gap:8px}.hists img{border:1px solid #eee}
.controls{margin:8px 0;display:flex;gap:10px;align-items:center}
.controls input{width:320px;padding:4px}.muted{color:#666}
td.err{min-width:260px;max-width:420px;word-break:break-word;color:#9a6700}
td.list{max-width:260px;font-size:12px}.scroll{overflow-x:auto;max-width:100%}
"""

_JS = """
(function(){
  var table=document.getElementById('clips'), body=table.tBodies[0];
  var rows=Array.prototype.slice.call(body.rows);
  var text=document.getElementById('filter'), status=document.getElementById('status');
  var shown=document.getElementById('shown');
  function key(cell){var v=cell.getAttribute('data-v');
    if(v!==null){return v===''?null:parseFloat(v);} return cell.textContent.toLowerCase();}
  function apply(){var q=text.value.toLowerCase(), s=status.value, n=0;
    rows.forEach(function(r){var ok=(!s||r.getAttribute('data-status')===s)&&
      (!q||r.textContent.toLowerCase().indexOf(q)>=0); r.style.display=ok?'':'none';
      if(ok){n++;}});
    shown.textContent=n+' of '+rows.length+' clips shown';}
  Array.prototype.forEach.call(table.tHead.rows[0].cells,function(th,i){
    th.addEventListener('click',function(){
      var asc=th.getAttribute('aria-sort')!=='ascending';
      Array.prototype.forEach.call(table.tHead.rows[0].cells,function(h){
        h.removeAttribute('aria-sort');});
      th.setAttribute('aria-sort',asc?'ascending':'descending');
      rows.sort(function(a,b){var x=key(a.cells[i]), y=key(b.cells[i]);
        if(x===y){return 0;} if(x===null){return 1;} if(y===null){return -1;}
        return (x<y?-1:1)*(asc?1:-1);});
      rows.forEach(function(r){body.appendChild(r);});});});
  text.addEventListener('input',apply); status.addEventListener('change',apply); apply();
})();
"""

_NUMERIC = {"n_hard_failed", "duration_s", "speed_m_s", "time_scale", "fell_at_s",
            "max_tilt_deg", "seconds"}


def _esc(value: Any) -> str:
    return html.escape("" if value is None else str(value))


def _fmt(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.3g}" if math.isfinite(value) else str(value)
    return str(value)


def _histogram_png(values: list[float], label: str) -> str:
    """A histogram as a base64 PNG."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.0, 2.6), dpi=100, layout="constrained")
    ax = fig.add_subplot()
    ax.hist(values, bins=min(30, max(5, int(math.sqrt(len(values))) + 1)), color="#4878a8",
            edgecolor="white")
    ax.set_xlabel(label)
    ax.set_ylabel("clips")
    ax.spines[["top", "right"]].set_visible(False)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _cell(col: str, value: Any) -> str:
    if col in _NUMERIC:
        v = "" if value is None else repr(float(value))
        return f'<td class="num" data-v="{v}">{_esc(_fmt(value))}</td>'
    if col == "status":
        return f'<td class="{_esc(value)}">{_esc(value)}</td>'
    if col == "error":
        return f'<td class="err">{_esc(value)}</td>'
    if col in ("hard_failures", "warnings"):
        return f'<td class="list">{_esc((value or "").replace(",", ", "))}</td>'
    return f"<td>{_esc(value)}</td>"


def _table(rows: list[dict[str, Any]], table_id: str | None = None) -> str:
    head = "".join(f"<th>{_esc(title)}</th>" for _, title in TABLE_COLUMNS)
    body = "\n".join(
        f'<tr data-status="{_esc(r["status"])}">'
        + "".join(_cell(col, r.get(col)) for col, _ in TABLE_COLUMNS) + "</tr>" for r in rows)
    ident = f' id="{table_id}"' if table_id else ""
    return (f'<div class="scroll"><table{ident}><thead><tr>{head}</tr></thead><tbody>\n'
            f"{body}\n</tbody></table></div>")


def _summary(data: ReportData) -> str:
    s = data.summary
    n = s["clips"] or 1
    cards = [("clips", s["clips"], ""), ("passed", s["passed"], "passed"),
             ("failed", s["failed"], "failed"), ("errors", s["errors"], "error"),
             ("pass rate", f"{100.0 * s['passed'] / n:.1f} %", "")]
    html_cards = "".join(f'<div class="card"><b class="{cls}">{_esc(v)}</b>{_esc(k)}</div>'
                         for k, v, cls in cards)
    meta = (f"robot {_esc(', '.join(s['robots']) or '-')}; fpca-robot "
            f"{_esc(', '.join(s['versions']) or '-')}; {s['workers']} workers; "
            f"{s['task_seconds']:.1f} s of task time; finished {_esc(s['first'])} to "
            f"{_esc(s['last'])}")
    return f'<div class="cards">{html_cards}</div><p class="muted">{meta}</p>'


def _checks(data: ReportData) -> str:
    if not data.checks:
        return "<p>No clip was validated.</p>"
    rows = "".join(
        f"<tr><td>{_esc(c.name)}</td><td>{'hard' if c.hard else 'soft'}</td>"
        f'<td><span class="barbg"><span class="bar" style="width:{160 * c.rate:.0f}px">'
        f"</span></span>{100 * c.rate:.1f} %</td><td class=\"num\">{c.passed} / {c.total}"
        "</td></tr>" for c in data.checks)
    return ("<table><thead><tr><th>check</th><th>kind</th><th>pass rate</th><th>clips</th>"
            f"</tr></thead><tbody>{rows}</tbody></table>")


def _histograms(data: ReportData) -> str:
    imgs = []
    for col, label in HISTOGRAMS:
        values = data.values.get(col, [])
        if values:
            imgs.append(f'<img alt="histogram of {_esc(col)}" src="data:image/png;base64,'
                        f'{_histogram_png(values, label)}">')
    return f'<div class="hists">{"".join(imgs)}</div>' if imgs else "<p>No values.</p>"


def render_html(data: ReportData) -> str:
    """The report page (one string; every image and script inline)."""
    worst = (_table(data.worst) if data.worst else "<p>Every clip passed.</p>")
    options = "".join(f'<option value="{s}">{s}</option>' for s in ("passed", "failed",
                                                                    "error"))
    title = f"fpca-robot batch report: {os.path.basename(data.db)}"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{_esc(title)}</title><style>{_CSS}</style></head><body>
<h1>{_esc(title)}</h1>
<h2>Summary</h2>{_summary(data)}
<h2>Pass rate per check</h2>{_checks(data)}
<h2>Distributions</h2>{_histograms(data)}
<h2>Worst clips</h2>{worst}
<h2>Every clip</h2>
<div class="controls"><input id="filter" type="search" placeholder="filter: any text">
<select id="status"><option value="">every status</option>{options}</select>
<span id="shown" class="muted"></span></div>
{_table(data.rows, "clips")}
<script>{_JS}</script>
</body></html>
"""


def write_report(db: str | os.PathLike[str], output: str | os.PathLike[str], *,
                 n_worst: int = 10) -> ReportData:
    """Read ``db`` and write its report to ``output`` atomically.

    Raises:
        BatchError: the database is missing or not a results database.
    """
    from fpca_robot.fileio import atomic_write

    data = load_report(db, n_worst=n_worst)
    page = render_html(data)
    with atomic_write(output) as fh:
        fh.write(page)
    return data
