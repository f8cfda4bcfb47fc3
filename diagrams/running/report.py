"""``report.html``: one self-contained page for a run folder or a sweep folder.

The page holds everything a reader looks at first: the figures (embedded as data, so the page can
be mailed alone), the metrics in the units the docs use with each criterion's verdict, the
resolved scenario, and links to the folder's other files (the meshcat recording, the log), all
relative to the folder. It is written into the staging folder with the other outputs, so it
always describes the run beside it.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

from active_damping.diagrams.running.results import write_atomically
from active_damping.diagrams.scenario.criteria import paper_verdicts, shown

STYLE = """
body { font-family: sans-serif; margin: 2em auto; max-width: 60em; color: #222; }
h1 { font-size: 1.4em; } h2 { font-size: 1.1em; margin-top: 1.6em; }
table { border-collapse: collapse; font-size: 0.9em; }
td, th { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: left; }
td.number { text-align: right; font-variant-numeric: tabular-nums; }
.passed { color: #176117; } .failed { color: #a31515; font-weight: bold; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.4em 0; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
"""


def _image(path: Path, title: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f'<figure><img alt="{html.escape(title)}" src="data:image/png;base64,{data}">'
            f'<figcaption>{html.escape(title)}</figcaption></figure>')


def _page(title: str, body: list[str]) -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>"
            + "\n".join(body) + "</body></html>\n")


def _links(names) -> str:
    items = "".join(f'<li><a href="{html.escape(name)}">{html.escape(name)}</a></li>'
                    for name in names)
    return f"<h2>Files</h2><ul>{items}</ul>" if names else ""


# A run's figures, in the order they are shown, with their captions.
RUN_FIGURES = (("positions.png", "positions: the box z1, the tool z3 and the estimate"),
               ("force.png", "contact force, the law's desired force and its phases"),
               ("energy.png", "where the environment's energy goes: the tool and its damper"),
               ("vision.png", "the last camera frame with the tracked edges"),
               ("lyapunov.png", "the Lyapunov function V3 of the full-state law"))
RUN_FILES = ("recording.html", "metrics.json", "log.csv", "log.npz", "scenario.yaml",
             "diagram.dot", "diagram.png")


def write_run_report(folder: Path, scenario, metrics: dict):
    """``folder/report.html`` for a run whose other outputs are in ``folder`` already (the
    staging folder: the page moves in with them)."""
    criteria = metrics.get("criteria", {})
    rows = []
    for key, value in metrics.items():
        if key == "criteria":
            continue
        check = criteria.get(key)
        if check is None or check["passed"] is None:
            verdict = ""
        else:
            state = "passed" if check["passed"] else "failed"
            verdict = (f'<span class="{state}">{state}</span> (limit '
                       f'{html.escape(shown(key, check["limit"]))})')
        rows.append(f"<tr><td>{html.escape(key)}</td><td class=\"number\">"
                    f"{html.escape(shown(key, value))}</td><td>{verdict}</td></tr>")
    passed = metrics.get("passed")
    state = "passed" if passed else "failed"
    body = [f"<h1>{html.escape(scenario.name)}</h1>",
            f"<p>{html.escape(scenario.description)}</p>",
            f'<p>Criteria: <span class="{state}">{state}</span>'
            + (" (the run diverged)" if metrics.get("diverged") else "") + "</p>"]
    for name, title in RUN_FIGURES:
        if (folder / name).exists():
            body.append(_image(folder / name, title))
    if getattr(scenario, "compare_with_paper", False):
        paper_rows = []
        for key, title, paper, verdict in paper_verdicts(metrics):
            state = "failed" if verdict == "missed" else "passed"
            paper_rows.append(
                f"<tr><td>{html.escape(title)}</td><td>{html.escape(paper)}</td>"
                f"<td class=\"number\">{html.escape(shown(key, metrics.get(key)))}</td>"
                f"<td><span class=\"{state}\">{html.escape(verdict)}</span></td></tr>")
        body.append("<h2>The paper's figures (Section V) beside this run's</h2><table><tr>"
                    "<th>figure</th><th>the paper</th><th>this run</th><th></th></tr>"
                    + "".join(paper_rows) + "</table>")
    body.append("<h2>Metrics</h2><table><tr><th>metric</th><th>value</th><th>criterion</th></tr>"
                + "".join(rows) + "</table>")
    body.append(_links([name for name in RUN_FILES if (folder / name).exists()]))
    if (folder / "scenario.yaml").exists():
        body.append("<h2>The resolved scenario</h2><pre>"
                    + html.escape((folder / "scenario.yaml").read_text()) + "</pre>")
    text = _page(f"{scenario.name}: active-damping run", body)
    write_atomically(folder / "report.html", lambda p: Path(p).write_text(text))


def _markdown_to_html(text: str) -> str:
    """The sweep summary's Markdown (headings, paragraphs, tables, lists) as HTML."""
    out, table = [], []

    def flush():
        if table:
            head, *rest = [[cell.strip() for cell in row.strip().strip("|").split("|")]
                           for row in table if not set(row.replace("|", "").strip()) <= {"-"}]
            out.append("<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in head)
                       + "</tr>" + "".join("<tr>" + "".join(
                           f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rest)
                       + "</table>")
            table.clear()

    for line in text.splitlines():
        if line.startswith("|"):
            table.append(line)
            continue
        flush()
        if line.startswith("## "):
            out.append(f"<h2>{html.escape(line[3:])}</h2>")
        elif line.startswith("# "):
            out.append(f"<h1>{html.escape(line[2:])}</h1>")
        elif line.startswith("- "):
            out.append(f"<p>&bull; {html.escape(line[2:])}</p>")
        elif line.strip():
            out.append(f"<p>{html.escape(line)}</p>")
    flush()
    return "\n".join(out)


def write_sweep_report(folder: Path, summary_text: str, images: list[str], title: str):
    """``folder/report.html`` for a sweep: its summary, then each map and metric plot."""
    body = [_markdown_to_html(summary_text)]
    for name in images:
        if (folder / name).exists():
            body.append(_image(folder / name, name.removesuffix(".png").replace("_", " ")))
    body.append(_links(["results.jsonl", "sweep.yaml", "summary.md"]))
    text = _page(title, body)
    write_atomically(folder / "report.html", lambda p: Path(p).write_text(text))
