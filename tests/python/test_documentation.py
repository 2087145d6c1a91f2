"""documentation/index.html inside every archive: generated from the same metadata as
modelDescription.xml (crates/wafer-fmu-tools/src/description/html.rs).

* it parses as HTML (Python's html.parser, tags balanced) and as XML (lxml);
* it lists every variable of the archive's modelDescription.xml, in order, with the same
  value reference, causality, variability, unit, range and start value (also with the
  exporter's configuration overrides applied);
* it is self-contained: no scripts, no external resources (no http(s) URL, no src=, no
  stylesheet link, no CSS url()), links only to anchors that exist in the page;
* the loop models' pages have the equations and the deviations from the paper;
* the fmpy usage snippet on each page runs as printed, next to the archive.
"""

import subprocess
import sys
import re
import zipfile
from html.parser import HTMLParser
from pathlib import Path

import pytest
from conftest import MODELS
from fmpy import read_model_description
from lxml import etree

DOC = "documentation/index.html"
VOID = {"meta", "br", "hr", "img", "input", "link", "col", "area", "base", "wbr", "source", "track", "embed", "param"}


class Page(HTMLParser):
    """Collects the variable rows, links, ids, <pre> blocks and tag balance of a page."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack, self.errors = [], []
        self.rows, self.hrefs, self.ids, self.tags = {}, [], set(), set()
        self.row = None
        self.cell = None
        self.pre, self.pres, self.section = None, [], None
        self.headings = []
        self.heading = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.add(tag)
        if tag not in VOID:
            self.stack.append(tag)
        if "id" in a:
            if a["id"] in self.ids:
                self.errors.append(f"duplicate id {a['id']}")
            self.ids.add(a["id"])
        if "href" in a:
            self.hrefs.append(a["href"])
        for k, v in a.items():
            if k in ("src", "srcset", "background", "poster", "data") or (v and "url(" in v):
                self.errors.append(f"<{tag} {k}={v!r}>")
        if tag == "tr" and a.get("id", "").startswith("v-"):
            self.row = {"start": a.get("data-start"), "cells": []}
            self.rows[a["id"][2:]] = self.row
        if tag == "td" and self.row is not None:
            self.cell = []
        if tag == "pre":
            self.pre = []
        if tag == "h2":
            self.heading = []
            self.section = a.get("id")

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes <{self.stack[-1] if self.stack else None}>")
        else:
            self.stack.pop()
        if tag == "td" and self.cell is not None:
            self.row["cells"].append("".join(self.cell).strip())
            self.cell = None
        if tag == "tr":
            self.row = None
        if tag == "pre":
            self.pres.append((self.section, "".join(self.pre)))
            self.pre = None
        if tag == "h2":
            self.headings.append("".join(self.heading))
            self.heading = None

    def handle_data(self, data):
        if self.cell is not None:
            self.cell.append(data)
        if self.pre is not None:
            self.pre.append(data)
        if self.heading is not None:
            self.heading.append(data)


def page_of(archive):
    with zipfile.ZipFile(archive) as z:
        assert DOC in z.namelist(), f"{archive.name} has no {DOC}"
        return z.read(DOC).decode("utf-8")


def parse(text):
    p = Page()
    p.feed(text)
    p.close()
    return p


def all_archives(folder):
    found = sorted(Path(folder).glob("*.fmu"))
    assert {f.stem for f in found} >= set(MODELS), found
    return found


def check_against_description(archive):
    text = page_of(archive)
    page = parse(text)
    assert not page.errors, page.errors
    assert page.stack == [], f"unclosed tags {page.stack}"
    etree.fromstring(text.encode("utf-8"))  # well-formed XML too
    with zipfile.ZipFile(archive) as z:
        md = etree.fromstring(z.read("modelDescription.xml"))
    variables = md.findall("ModelVariables/ScalarVariable")
    assert list(page.rows) == [v.get("name") for v in variables], "variables or their order differ from the XML"
    for v in variables:
        t = v[0]
        row = page.rows[v.get("name")]
        index, name, vr, causality, variability, initial, ty, unit, lo, hi, start, desc = row["cells"]
        what = f"{archive.stem}.{name}"
        assert name == v.get("name") and vr == v.get("valueReference"), what
        assert (causality, variability, initial or None) == (v.get("causality"), v.get("variability"), v.get("initial")), what
        assert ty.split()[0] == t.tag and (ty.split()[1:] or [None])[0] == t.get("declaredType"), what
        assert (unit or None) == t.get("unit"), what
        assert (lo or None, hi or None) == (t.get("min"), t.get("max")), what
        assert row["start"] == (t.get("start") or ""), f"{what}: page start {row['start']!r}, XML {t.get('start')!r}"
        assert start.split(" ")[0] == (t.get("start") or ""), what
        # The page renders the description's `code` spans as <code>: the same text without backticks.
        assert desc == (v.get("description") or "").replace("`", ""), what
    return text, page


def test_every_page_parses_and_lists_the_variables_of_its_xml(fmus):
    for archive in all_archives(fmus["WaferStagePlant"].parent):
        check_against_description(archive)


def test_overrides_reach_the_page_as_they_reach_the_xml(wafer_bin, tmp_path):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text('[plant]\nmass = 12.5\nnoise_seed = 9\n[controller]\nalgorithm = "SMC"\nh1 = 400.0\n')
    out = tmp_path / "out"
    p = subprocess.run([str(wafer_bin), "export", "--config", str(cfg), "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    for archive in all_archives(out):
        check_against_description(archive)
    _, plant = check_against_description(out / "WaferStagePlant.fmu")
    assert plant.rows["mass"]["start"] == "12.5" and plant.rows["noise_seed"]["start"] == "9"
    assert "(default 10.0)" in plant.rows["mass"]["cells"][10]
    _, ctrl = check_against_description(out / "WaferStageController.fmu")
    assert ctrl.rows["algorithm"]["cells"][10].startswith("2 (SMC)")


def test_pages_are_self_contained(fmus):
    for archive in all_archives(fmus["WaferStagePlant"].parent):
        text = page_of(archive)
        page = parse(text)
        for bad in ("http://", "https://", "src=", "//cdn", "@import", "url("):
            assert bad not in text, f"{archive.name}: {bad!r}"
        assert not page.tags & {"script", "link", "img", "iframe", "object", "embed", "base"}, page.tags
        assert "style" in page.tags
        for href in page.hrefs:
            assert href.startswith("#") and href[1:] in page.ids, f"{archive.name}: link {href!r}"


# The chapter of the model reference (docs/model.md) that each loop model's page includes.
CHAPTERS = {
    "ScanTrajectory": ("3. The scan trajectory: ScanTrajectory", "s-3-the-scan-trajectory-scantrajectory"),
    "WaferStagePlant": ("2. The plant: WaferStagePlant", "s-2-the-plant-waferstageplant"),
    "WaferStageController": ("4. The controllers: WaferStageController", "s-4-the-controllers-waferstagecontroller"),
}


@pytest.mark.parametrize("model", MODELS)
def test_loop_models_document_equations_and_deviations(fmus, model):
    page = parse(page_of(fmus[model]))
    title, anchor = CHAPTERS[model]
    assert title in page.headings and "8. Deviations from the paper" in page.headings, page.headings
    equations = [t for s, t in page.pres if s == anchor]
    assert equations, f"{model}: no equation block in its chapter"


def test_pages_include_the_model_reference_verbatim(fmus):
    """Every equation block of a page's chapter is the block of docs/model.md, character for character."""
    reference = (Path(__file__).resolve().parents[2] / "docs" / "model.md").read_text()
    blocks = set(re.findall(r"```\n(.*?)```", reference, re.S))
    for model, (_, anchor) in CHAPTERS.items():
        page = parse(page_of(fmus[model]))
        mine = [t for s, t in page.pres if s == anchor]
        assert mine and all(t in blocks for t in mine), f"{model}: a block differs from docs/model.md"


def test_documentation_is_byte_identical_across_exports(wafer_bin, tmp_path):
    pages = []
    for name in ("a", "b"):
        p = subprocess.run([str(wafer_bin), "export", "--out", str(tmp_path / name)], capture_output=True, text=True, timeout=60)
        assert p.returncode == 0, p.stderr
        pages.append({f.name: page_of(f) for f in all_archives(tmp_path / name)})
    assert pages[0] == pages[1]


def test_usage_snippets_run_as_printed(fmus, tmp_path):
    folder = fmus["WaferStagePlant"].parent
    for archive in all_archives(folder):
        page = parse(page_of(archive))
        snippets = [t for s, t in page.pres if s == "usage"]
        assert len(snippets) == 1, f"{archive.name}: {len(snippets)} usage snippets"
        script = tmp_path / f"{archive.stem}_usage.py"
        script.write_text(snippets[0])
        p = subprocess.run([sys.executable, str(script)], cwd=folder, capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, f"{archive.name}'s snippet failed:\n{snippets[0]}\n{p.stdout[-2000:]}\n{p.stderr[-3000:]}"
        last = p.stdout.strip().splitlines()[-1].split()
        assert float(last[0]) == pytest.approx(float(read_model_description(str(archive)).defaultExperiment.stopTime))
