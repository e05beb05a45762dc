"""Checks the built documentation site (docs/_build/html) without the network.

1. Internal links: every relative href/src of every page points to a file of the site, and every
   #fragment to an id in that file.
2. The navigation: no two of its entries share a title (two pages, or two top-level headings of
   one page, listed under the same name).
3. The API reference: every name of ``beetlecal.__all__`` has a page, and every page of a public
   name (not of a module) shows an Examples section with a doctest.
4. A real browser (headless Chromium through selenium and Debian's chromedriver): the landing page,
   the calibrate_accelerometer API page and a concept page render with their title, navigation and
   search box and log no JavaScript error, the concept page's formulas are typeset (MathJax comes
   with the site), and a search finds a concept page. The landing page's screenshot is saved
   as docs/_build/screenshot.png.

Usage: python .ci/check_docs.py [--links-only] [SITE]   (SITE defaults to docs/_build/html;
--links-only skips the browser, 4.)
"""

from __future__ import annotations

import re
import shutil
import sys
import time
from collections import defaultdict
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

ROOT = Path(__file__).resolve().parents[1]
PAGES = {  # page -> what its title must contain
    "index.html": "beetlecal",
    "api/generated/beetlecal.calibrate_accelerometer.html": "calibrate_accelerometer",
    "concepts/accelerometer.html": "accelerometer model",
}
MATH_PAGE = "concepts/accelerometer.html"  # its formulas must be typeset (MathJax served by the site)
SEARCH = ("gauge", "The unobservable rotation and the gauges")  # a query and a title it must find


class _Links(HTMLParser):
    """The ids of a page and the relative links it makes."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.links: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if name in ("id", "name") and value:
                self.ids.add(value)
            if name in ("href", "src") and value and not urlsplit(value).scheme and not value.startswith("//"):
                self.links.append(value)


def broken_links(site: Path) -> list[str]:
    """``page: link`` for every relative link that leads to no file or to no id in it."""
    parsed: dict[Path, _Links] = {}

    def parse(path: Path) -> _Links:
        if path not in parsed:
            parser = _Links()
            parser.feed(path.read_text(encoding="utf-8", errors="replace"))
            parsed[path] = parser
        return parsed[path]

    broken = []
    for page in sorted(site.rglob("*.html")):
        for link in parse(page).links:
            parts = urlsplit(link)
            target = page if not parts.path else (page.parent / unquote(parts.path)).resolve()
            if target.is_dir():
                target = target / "index.html"
            if not target.is_file():
                broken.append(f"{page.relative_to(site)}: {link} (no such file)")
            elif parts.fragment and target.suffix == ".html" and unquote(parts.fragment) not in parse(target).ids:
                broken.append(f"{page.relative_to(site)}: {link} (no id {parts.fragment!r})")
    return broken


class _Navigation(HTMLParser):
    """The (href, text) of every link inside furo's sidebar tree (``div.sidebar-tree``)."""

    def __init__(self) -> None:
        super().__init__()
        self.depth = 0  # open <div>s from the sidebar tree's own, 0 outside it
        self.links: list[tuple[str, str]] = []
        self._href: str | None = None
        self._text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        classes = (dict(attrs).get("class") or "").split()
        if tag == "div" and (self.depth or "sidebar-tree" in classes):
            self.depth += 1
        elif tag == "a" and self.depth:
            self._href, self._text = dict(attrs).get("href") or "", []

    def handle_endtag(self, tag: str) -> None:
        if tag == "div" and self.depth:
            self.depth -= 1
        elif tag == "a" and self._href is not None:
            self.links.append((self._href, "".join(self._text).strip()))
            self._href = None

    def handle_data(self, data: str) -> None:
        if self._href is not None:
            self._text.append(data)


def duplicate_nav_titles(site: Path) -> list[str]:
    """``title: href, href`` for every title the sidebar (the same on every page) lists for more
    than one target: two pages with one title, or a page whose second top-level heading shows
    as an entry of its own."""
    parser = _Navigation()
    parser.feed((site / "index.html").read_text(encoding="utf-8", errors="replace"))
    if len(parser.links) < 5:
        return [f"index.html: {len(parser.links)} links in the sidebar tree (furo's navigation), expected the site's"]
    targets: dict[str, set[str]] = defaultdict(set)
    for href, text in parser.links:
        targets[text].add(href)
    return [f"navigation: {t!r} names {', '.join(sorted(h))}" for t, h in sorted(targets.items()) if len(h) > 1]


_EXAMPLE = re.compile(r'<p class="rubric">Examples</p>.*?&gt;&gt;&gt;', re.DOTALL)


def _api_object(stem: str) -> object:
    """The object a page of api/generated documents, from its file name (``beetlecal.plot.allan``)."""
    import importlib

    parts = stem.split(".")
    for split in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:split]))
        except ImportError:
            continue
        for part in parts[split:]:
            obj = getattr(obj, part)
        return obj
    raise ImportError(stem)


def pages_without_examples(site: Path) -> list[str]:
    """Every public name's reference page shows an example (a rubric "Examples" then a doctest)."""
    import inspect

    import beetlecal

    generated = site / "api" / "generated"
    problems = [
        f"api/generated/beetlecal.{n}.html: missing"
        for n in beetlecal.__all__
        if not (generated / f"beetlecal.{n}.html").is_file()
    ]
    for page in sorted(generated.glob("beetlecal*.html")):
        if inspect.ismodule(_api_object(page.stem)):
            continue
        if not _EXAMPLE.search(page.read_text(encoding="utf-8", errors="replace")):
            problems.append(f"{page.relative_to(site)}: no Examples section with a >>> line")
    return problems


def _browser():  # -> selenium WebDriver
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver_path = shutil.which("chromedriver") or "/usr/bin/chromedriver"
    if chromium is None:
        raise SystemExit("check_docs: chromium not found (apt-get install -y chromium chromium-driver)")
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for flag in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--window-size=1280,900",
        "--allow-file-access-from-files",
    ):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver_path), options=options)


def _page_problems(driver, site: Path, page: str, title_part: str) -> list[str]:
    from selenium.webdriver.common.by import By

    driver.get(site.joinpath(page).as_uri())
    problems = []
    if title_part not in driver.title:
        problems.append(f"title {driver.title!r} does not contain {title_part!r}")
    navigation = driver.find_elements(By.CSS_SELECTOR, "nav.sidebar-tree a.reference, .sidebar-tree a")
    if len([a for a in navigation if a.is_displayed()]) < 5:
        problems.append(f"navigation: {len(navigation)} links in the sidebar, expected the site's pages")
    search = driver.find_elements(By.CSS_SELECTOR, "form[role=search] input[name=q], input.sidebar-search")
    if not any(box.is_displayed() for box in search):
        problems.append("no visible search box")
    if page == MATH_PAGE and not _wait_for(driver, "mjx-container"):
        problems.append("no formula typeset by MathJax within 20 s")
    errors = [entry["message"] for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]
    problems += [f"JavaScript error: {message}" for message in errors]
    return [f"{page}: {p}" for p in problems]


def _wait_for(driver, css: str, seconds: float = 20.0) -> bool:
    from selenium.webdriver.common.by import By

    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if driver.find_elements(By.CSS_SELECTOR, css):
            return True
        time.sleep(0.25)
    return False


def _search_problems(driver, site: Path) -> list[str]:
    from selenium.webdriver.common.by import By

    query, expected = SEARCH
    driver.get(site.joinpath("search.html").as_uri() + f"?q={query}")
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        titles = [a.text for a in driver.find_elements(By.CSS_SELECTOR, "#search-results li a")]
        if any(expected in t for t in titles):
            return [
                f"search.html: JavaScript error: {e['message']}"
                for e in driver.get_log("browser")
                if e["level"] == "SEVERE"
            ]
        time.sleep(0.25)
    return [f"search.html?q={query}: no result titled {expected!r} within 20 s"]


def browser_problems(site: Path, screenshot: Path) -> list[str]:
    driver = _browser()
    try:
        problems = []
        for page, title_part in PAGES.items():
            problems += _page_problems(driver, site, page, title_part)
            if page == "index.html":
                driver.save_screenshot(str(screenshot))
        problems += _search_problems(driver, site)
        return problems
    finally:
        driver.quit()


def main(argv: list[str]) -> int:
    links_only = "--links-only" in argv
    args = [a for a in argv if not a.startswith("--")]
    site = (Path(args[0]) if args else ROOT / "docs" / "_build" / "html").resolve()
    if not (site / "index.html").is_file():
        print(f"check_docs: no built site at {site}", file=sys.stderr)
        return 1
    problems = broken_links(site)
    print(f"internal links: {len(problems)} broken in {sum(1 for _ in site.rglob('*.html'))} pages")
    navigation = duplicate_nav_titles(site)
    print(f"navigation: {len(navigation)} titles shared by two entries")
    examples = pages_without_examples(site)
    print(f"API reference: {len(examples)} pages of public names without an example")
    problems += navigation + examples
    if not links_only:
        screenshot = site.parent / "screenshot.png"
        found = browser_problems(site, screenshot)
        print(f"browser: {len(PAGES)} pages and a search checked, {len(found)} problems; screenshot {screenshot}")
        problems += found
    for problem in problems:
        print("  " + problem, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
