"""The report of the quick study renders: every section and figure, offline, matching the run store."""
import base64
import json
import sqlite3
from html.parser import HTMLParser

import pytest

from test_study import run_quick_study

# the report's contents as issue 7 lists them, by section id
EXPECTED = {
    "contact": [], "design": ["design_fit.png"], "surface": ["rsm_contours.png"], "solution": [],
    "verification": ["verification.png"], "fracture": ["fracture_probability.png"],
    "size_effect": ["size_effect.png"], "damage": ["damage_fit.png"], "compression": ["compression_curves.png"],
    "milling": ["milling_sizes.png"], "reproduction": [], "provenance": [],
}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


class Outline(HTMLParser):
    """Sections, their figures and tables, and every external reference."""

    def __init__(self):
        super().__init__()
        self.sections, self.current, self.external, self.cells = {}, None, [], []
        self._in_td = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "section":
            self.current = a["id"]
            self.sections[self.current] = {"figures": [], "images": [], "tables": 0}
        elif tag == "figure":
            self.sections[self.current]["figures"].append(a["data-file"])
        elif tag == "img":
            self.sections[self.current]["images"].append(a["src"])
        elif tag == "table" and self.current:
            self.sections[self.current]["tables"] += 1
        elif tag == "td":
            self._in_td = True
            self.cells.append((self.current, ""))
        for key in ("src", "href"):
            if key in a and not (a[key].startswith("data:") or a[key].startswith("#")):
                self.external.append(a[key])
        if tag in ("script", "link"):
            self.external.append(tag)

    def handle_endtag(self, tag):
        if tag == "td":
            self._in_td = False

    def handle_data(self, data):
        if self._in_td:
            sec, text = self.cells[-1]
            self.cells[-1] = (sec, text + data)


@pytest.fixture
def report(tmp_path_factory):
    _, out, _ = run_quick_study(tmp_path_factory)
    parser = Outline()
    parser.feed((out / "report.html").read_text(encoding="utf-8"))
    return out, parser


def test_every_section_and_figure_is_present(report):
    _, html = report
    assert list(html.sections) == list(EXPECTED)
    for sid, figures in EXPECTED.items():
        assert html.sections[sid]["figures"] == figures, sid
        for src in html.sections[sid]["images"]:
            assert src.startswith("data:image/png;base64,")
            assert base64.b64decode(src.split(",", 1)[1])[:8] == PNG_MAGIC
    for sid in ("contact", "design", "surface", "solution", "verification", "compression", "milling",
                "reproduction", "provenance"):
        assert html.sections[sid]["tables"] >= 1, sid


def test_opens_offline(report):
    _, html = report
    assert html.external == []


def test_design_table_shows_the_stored_angles(report):
    """The angles in the design table are those the run store holds, read here with sqlite3."""
    out, html = report
    with sqlite3.connect(out / "runs.sqlite") as db:
        stored = [json.loads(r)["angle_deg"] for (r,) in
                  db.execute("SELECT result FROM runs WHERE kind = 'repose' AND status = 'done'")]
    design = json.loads((out / "stages" / "doe.json").read_text())["result"]["design"]
    shown = {float(text) for sec, text in html.cells if sec == "design" and text.replace(".", "").isdigit()
             and "." in text}
    for run in design:
        assert any(abs(run["angle_deg"] - s) < 1e-9 for s in stored)
        assert float(f"{run['angle_deg']:.5g}") in shown


def test_json_and_png_files(report):
    out, _ = report
    data = json.loads((out / "report.json").read_text())
    assert data["sections"] == list(EXPECTED)
    assert data["provenance"]["quick"] is True and data["provenance"]["seed"] == 2024
    assert set(data["provenance"]["stages"]) == {"lab", "doe", "rsm", "solve", "verify", "tavares", "compression",
                                                   "mill"}
    for sid, files in EXPECTED.items():
        paths = data["figures"][sid]
        assert [p.rsplit("/", 1)[-1] for p in paths] == files
        for p in paths:
            assert (out / "figures" / p.rsplit("/", 1)[-1]).read_bytes()[:8] == PNG_MAGIC


@pytest.mark.parametrize("p, says", [(0.0035, "The model is significant (p = 0.0035, below 0.05)."),
                                     (0.38, "The model is not significant (p = 0.38, not below 0.05)")])
def test_surface_says_whether_the_model_is_significant(p, says):
    from graindem.report import _surface_body

    anova = [{"source": "Model", "SS": 213.3, "df": 9.0, "MS": 23.7, "F": 1.29, "p": p},
             {"source": "Residual", "SS": 128.8, "df": 7.0, "MS": 18.4, "F": None, "p": None}]
    html = _surface_body({"equation": "angle_deg = 28.5", "r2": 0.62, "adj_r2": 0.14, "pred_r2": 0.13, "anova": anova})
    assert says in html
