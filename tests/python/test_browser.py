"""Every archive's documentation page as a reader sees it: rendered by headless Chromium (the
distribution's package, driven through its ChromeDriver) in a 1280 x 900 window.

* nothing is wider than the window: no element's box reaches past its right edge, the
  page does not scroll sideways, and no box inside it does either (a table in a box with
  ``overflow-x: auto`` fits it: no horizontal scroll bar);
* no raw Markdown: headings, the contents and the text outside code blocks carry no
  backticks, ``**`` or leading ``#``;
* equations are readable: the equation blocks are preformatted monospace text that wraps
  inside the window;
* every link and image resolves inside the archive: a ``#anchor`` names an element of the
  page, a relative link a file of the unpacked archive, an image loads; nothing points
  outside.

The same checks hold for the report of ``wafer-fmu analyze`` (its figures embedded as data
URIs).

``.ci/run`` installs chromium and chromium-driver; elsewhere the test is skipped with its
reason when they are missing.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from conftest import ARCHIVES, dist3_dir, dist_dir, in_ci

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
WIDTH, HEIGHT = 1280, 900

if not (CHROMIUM.is_file() and CHROMEDRIVER.is_file()):
    if in_ci():
        raise RuntimeError(f"CI installs chromium and chromium-driver (.ci/run), but {CHROMIUM} or {CHROMEDRIVER} is missing")
    pytest.skip(f"no {CHROMIUM} or {CHROMEDRIVER} (apt-get install chromium chromium-driver; .ci/run installs them)",
                allow_module_level=True)

from selenium import webdriver  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    profile = tmp_path_factory.mktemp("chromium-profile")
    for a in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              f"--user-data-dir={profile}", f"--window-size={WIDTH},{HEIGHT}"):
        opts.add_argument(a)
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)
    try:
        yield driver
    finally:
        driver.quit()


PAGES = [(v, m) for v in ("FMI 2.0", "FMI 3.0") for m in ARCHIVES]


@pytest.fixture(scope="module")
def unpacked(tmp_path_factory):
    root = tmp_path_factory.mktemp("pages")
    out = {}
    for version, model in PAGES:
        archive = (dist_dir() if version == "FMI 2.0" else dist3_dir()) / f"{model}.fmu"
        assert archive.is_file(), f"missing archive {archive}"
        folder = root / version.replace(" ", "").replace(".", "") / model
        with zipfile.ZipFile(archive) as z:
            z.extractall(folder)
        out[(version, model)] = folder
    return out


OVERFLOW = """
const w = window.innerWidth, out = [];
for (const e of document.querySelectorAll('body *')) {
  const r = e.getBoundingClientRect();
  if (r.width > 0 && r.right > w + 0.5)
    out.push(`${e.tagName.toLowerCase()}${e.id ? '#' + e.id : ''} reaches ${Math.round(r.right)} px: `
             + e.textContent.trim().slice(0, 60));
}
return [w, document.documentElement.scrollWidth, out.slice(0, 5)];
"""

SCROLL_BOXES = """
const out = [];
for (const e of document.querySelectorAll('body *')) {
  const o = getComputedStyle(e).overflowX;
  if ((o === 'auto' || o === 'scroll') && e.scrollWidth > e.clientWidth)
    out.push(`${e.tagName.toLowerCase()}${e.id ? '#' + e.id : ''}${e.className ? '.' + e.className : ''}: `
             + `${e.scrollWidth} px of content in a ${e.clientWidth} px box`);
}
return out.slice(0, 5);
"""

RAW_MARKDOWN = """
const bad = [];
const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
for (let n = walker.nextNode(); n; n = walker.nextNode()) {
  if (n.parentElement.closest('pre, code')) continue;
  const t = n.textContent;
  if (t.includes('`') || t.includes('**') || /^\\s*#{1,6} /.test(t))
    bad.push(`${n.parentElement.tagName.toLowerCase()}: ${t.trim().slice(0, 80)}`);
}
return bad.slice(0, 5);
"""

LINKS = """
const out = [];
for (const a of document.querySelectorAll('a[href]')) out.push(['a', a.getAttribute('href')]);
for (const i of document.querySelectorAll('img')) out.push(['img', i.getAttribute('src'), i.complete && i.naturalWidth > 0]);
for (const e of document.querySelectorAll('link[href], script[src], iframe[src]'))
  out.push([e.tagName.toLowerCase(), e.getAttribute('href') || e.getAttribute('src')]);
return out;
"""

EQUATIONS = """
return Array.from(document.querySelectorAll('pre')).map(p => {
  const s = getComputedStyle(p);
  return [s.fontFamily, s.whiteSpace, p.textContent.length];
});
"""


@pytest.mark.parametrize("version, model", PAGES, ids=[f"{v}-{m}" for v, m in PAGES])
def test_the_documentation_page_renders_inside_the_window_without_raw_markdown(browser, unpacked, version, model):
    folder = unpacked[(version, model)]
    page = folder / "documentation" / "index.html"
    browser.get(page.as_uri())
    assert browser.title.startswith(model), browser.title
    check_page(browser, page, folder, f"{version} {model}")


def test_the_analysis_report_renders_inside_the_window(browser, wafer_bin, tmp_path):
    """``wafer-fmu analyze``'s report.html: self-contained, its figures embedded and loaded."""
    p = subprocess.run([str(wafer_bin), "analyze", "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    page = tmp_path / "report.html"
    browser.get(page.as_uri())
    check_page(browser, page, tmp_path, "analysis report", contents=False)
    images = browser.execute_script("return Array.from(document.images).map(i => [i.alt, i.naturalWidth])")
    assert sorted(alt for alt, _ in images) == ["Bode plot", "Nyquist plot"], images
    assert all(width >= 800 for _, width in images), images


def test_the_analysis_report_of_a_plant_renders_inside_the_window(browser, wafer_bin, tmp_path):
    """``wafer-fmu analyze --plant``'s report.html (the project's plant, measured through its FMU)."""
    p = subprocess.run([str(wafer_bin), "analyze", "--plant", str(dist_dir() / "WaferStagePlant.fmu"), "--response", "measured",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    page = tmp_path / "report.html"
    browser.get(page.as_uri())
    check_page(browser, page, tmp_path, "analysis report of a plant", contents=False)
    images = browser.execute_script("return Array.from(document.images).map(i => [i.alt, i.naturalWidth])")
    assert sorted(alt for alt, _ in images) == ["Bode plot", "Nyquist plot"], images
    assert "measured through the FMU" in browser.page_source


def check_page(browser, page, folder, what, contents=True):
    """The checks of the module doc on the page loaded in `browser`; `folder` is what the
    page may link into (the unpacked archive)."""
    width, scroll_width, wide = browser.execute_script(OVERFLOW)
    assert width == WIDTH
    assert not wide, f"{what}: elements wider than the {WIDTH} px window: {wide}"
    assert scroll_width <= width, f"{what}: the page scrolls sideways ({scroll_width} px)"
    boxes = browser.execute_script(SCROLL_BOXES)
    assert not boxes, f"{what}: boxes that scroll sideways: {boxes}"

    raw = browser.execute_script(RAW_MARKDOWN)
    assert not raw, f"{what}: raw Markdown in the rendered text: {raw}"
    if contents:
        entries = [a.text for a in browser.find_elements("css selector", "nav a")]
        assert entries and not any("`" in c or "**" in c for c in entries), entries

    blocks = browser.execute_script(EQUATIONS)
    assert blocks, f"{what}: no preformatted block (equations, the fmpy example)"
    for family, white_space, _ in blocks:
        assert "mono" in family.lower(), family
        assert white_space == "pre-wrap", white_space

    ids = set(browser.execute_script("return Array.from(document.querySelectorAll('[id]')).map(e => e.id)"))
    for kind, target, *loaded in browser.execute_script(LINKS):
        assert target, f"{what}: a {kind} without a target"
        assert "://" not in target and not target.startswith("//"), f"{what}: {kind} points outside: {target}"
        if target.startswith("data:"):
            assert kind == "img" and target.startswith("data:image/png;base64,"), f"{what}: {target[:40]}"
        elif target.startswith("#"):
            assert target[1:] in ids, f"{what}: link {target} names no element of the page"
        else:
            path = (page.parent / target.split("#")[0]).resolve()
            assert path.is_relative_to(folder.resolve()) and path.is_file(), f"{what}: {target} is not in the archive"
        if kind == "img":
            assert loaded[0], f"{what}: image {target[:40]} did not load"


def test_the_browser_sees_a_page_that_overflows(browser, tmp_path):
    """The check itself: a table wider than the window, the box that scrolls to show it and a
    heading with backticks are caught."""
    page = tmp_path / "wide.html"
    page.write_text("<!DOCTYPE html><html><body><nav><a href='#x'>4. The `Thing`</a></nav><h2 id='x'>4. The `Thing`</h2>"
                    "<div style='overflow-x:auto'><table><tr>" + "<td>wide&nbsp;cell&nbsp;text</td>" * 80 + "</tr></table></div>"
                    "</body></html>")
    browser.get(page.as_uri())
    _, _, wide = browser.execute_script(OVERFLOW)
    assert any(w.startswith("table") for w in wide), wide
    boxes = browser.execute_script(SCROLL_BOXES)
    assert len(boxes) == 1 and boxes[0].startswith("div: "), boxes
    assert browser.execute_script(RAW_MARKDOWN), "backticks outside code are found"
    shutil.rmtree(tmp_path, ignore_errors=True)
