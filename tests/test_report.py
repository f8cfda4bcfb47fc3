"""report.html: one self-contained page in every run folder and every sweep folder: every image
embedded, every link inside the folder, the metrics with their units and verdicts."""

import base64
import json
from html.parser import HTMLParser
from pathlib import Path

from active_damping.diagrams.commands.cli import main


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.links, self.text = [], [], []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs.get("src", ""))
        if tag == "a":
            self.links.append(attrs.get("href", ""))

    def handle_data(self, data):
        self.text.append(data)


def _parsed(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text())
    return page


def _self_contained(folder: Path, page: _Page):
    assert page.images
    for source in page.images:
        assert source.startswith("data:image/png;base64,"), source[:40]
        assert base64.b64decode(source.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    for href in page.links:
        assert "://" not in href and not href.startswith("/"), href
        assert (folder / href).is_file(), href


def test_a_run_folder_has_its_report(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "ideal", "--out", str(out), "--quiet"]) == 0
    page = _parsed(out / "report.html")
    _self_contained(out, page)
    text = " ".join(page.text)
    metrics = json.loads((out / "metrics.json").read_text())
    assert f"{1e3 * metrics['residual_amplitude']:.4g} mm" in text
    assert "passed" in text and "Full-state backstepping damping" in text
    assert "recording.html" in page.links and "metrics.json" in page.links
    assert "contact_normal" in text          # the resolved scenario
    # The manifest owns it: the next run replaces it.
    assert "report.html" in json.loads((out / ".active-damping-run.json").read_text())["files"]


def test_a_sweep_folder_has_its_report_with_its_maps(tmp_path):
    sweep = tmp_path / "sweep.in.yaml"
    sweep.write_text("scenario: ideal\noverrides:\n  simulation.duration: 0.6\ngrid:\n"
                     "  controller.k3: [20.0, 30.0]\n  environment.masses: [[9.0], [11.0]]\n")
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    page = _parsed(out / "report.html")
    _self_contained(out, page)
    assert len(page.images) == 3               # one pass-rate map, two metric plots
    assert "results.jsonl" in page.links
    assert any("Sweep of" in text for text in page.text)


def test_a_paper_scenarios_report_sets_the_papers_figures_beside_its_own(tmp_path):
    out = tmp_path / "paper"
    assert main(["run", "paper_synthetic", "--out", str(out), "--quiet"]) == 0
    text = " ".join(_parsed(out / "report.html").text)
    assert "The paper's figures (Section V) beside this run's" in text
    assert "30-36 N (just below 35 N)" in text and "missed" in text
