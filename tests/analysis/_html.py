"""HTML reports read back: ``Page`` (html.parser) for their structure, ``measure_in_chromium``
for their layout in a real browser (headless Chromium, where installed)."""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

#: the page width the reports must fit [px]
PAGE_PX = 1280


class Page(HTMLParser):
    """What the tests read from a report: section ids and their text, the table of contents'
    links, each ``<details>`` summary and the tables inside it, each table's enclosing boxes."""

    def __init__(self) -> None:
        super().__init__()
        self.stack: list[tuple[str, dict[str, str]]] = []
        self.sections: dict[str, str] = {}
        self.toc: list[str] = []
        self.details: list[dict[str, object]] = []
        self.tables: list[dict[str, object]] = []
        self.style = ""
        self._section: str | None = None
        self._in_style = False

    def handle_starttag(self, tag, attrs):
        a = {k: v or "" for k, v in attrs}
        if tag == "section":
            self._section = a.get("id")
            self.sections[self._section] = ""
        if tag == "a" and any(t == "nav" for t, _ in self.stack):
            self.toc.append(a["href"])
        if tag == "details":
            self.details.append({"summary": "", "rows": 0})
        if tag == "table":
            self.tables.append(
                {
                    "in_scroll": any("scroll" in x.get("class", "").split() for _, x in self.stack),
                    "in_details": any(t == "details" for t, _ in self.stack),
                    "rows": 0,
                    "section": self._section,
                }
            )
        if tag == "tr" and self.tables:
            self.tables[-1]["rows"] += 1
            if any(t == "details" for t, _ in self.stack):
                self.details[-1]["rows"] += 1
        if tag == "style":
            self._in_style = True
        if tag not in ("meta", "img", "br"):
            self.stack.append((tag, a))

    def handle_endtag(self, tag):
        if tag == "section":
            self._section = None
        if tag == "style":
            self._in_style = False
        while self.stack:
            t, _ = self.stack.pop()
            if t == tag:
                break

    def handle_data(self, data):
        if self._in_style:
            self.style += data
        if self._section is not None:
            self.sections[self._section] += data + " "
        if any(t == "summary" for t, _ in self.stack) and self.details:
            self.details[-1]["summary"] += data


def parse(path: Path) -> Page:
    page = Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


MEASURE = """<script>
function measure(label) {
  const d = document.documentElement;
  const boxes = [...document.querySelectorAll('.scroll')].filter(b => b.offsetParent !== null);
  // every element laid out on the page itself (inside a scrolling box, the box is what counts)
  const all = [...document.body.querySelectorAll('*')].filter(
    e => e.offsetParent !== null && (e.classList.contains('scroll') || !e.closest('.scroll')));
  return {
    label: label, page_scroll: d.scrollWidth, page_client: d.clientWidth,
    widest_right: Math.max(...all.map(e => e.getBoundingClientRect().right)),
    boxes: boxes.length,
    boxes_scrolling: boxes.filter(b => b.scrollWidth > b.clientWidth + 1).length,
  };
}
const closed = measure('closed');
document.querySelectorAll('details').forEach(x => { x.open = true; });
const opened = measure('open');
document.body.setAttribute('data-measured', JSON.stringify([closed, opened]));
</script>"""


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def measure_in_chromium(report: Path, tmp: Path) -> list[dict]:
    """The page laid out at ``PAGE_PX`` wide: its scroll width, client width, the right edge of
    the widest element on the page itself, its scrolling boxes; with every ``<details>``
    closed, then open."""
    probe = tmp / "probe.html"
    text = report.read_text(encoding="utf-8")
    probe.write_text(text.replace("</body>", MEASURE + "</body>"), encoding="utf-8")
    browser = chromium()
    assert browser is not None
    res = subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={tmp / 'profile'}",
            f"--window-size={PAGE_PX},900",
            "--dump-dom",
            probe.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    m = re.search(r"data-measured=\"([^\"]*)\"", res.stdout)
    assert m, (res.returncode, res.stderr[-2000:])
    return json.loads(html.unescape(m.group(1)))


def assert_fits(states: list[dict]) -> None:
    """No sideways scrolling of the page: nothing laid out beyond its width."""
    for state in states:
        assert state["page_client"] <= PAGE_PX
        assert state["page_scroll"] <= state["page_client"], state
        assert state["widest_right"] <= state["page_client"] + 0.5, state
        assert state["boxes"] > 0
