"""The documentation site: built by ``make docs``'s command in quick mode, its notebooks executed once, and opened in Chromium.

The build executes every notebook (at the reduced size, ``AIF_CMAB_QUICK=1``) through myst-nb's
jupyter-cache, the one execution that ``make test`` runs: this test then reads each notebook's
executed outputs from that cache. The cache is keyed by the code, the libraries, the machine and the
environment (``docs/notebook_cache.py``), so a rebuild or a fresh clone of unchanged sources executes
nothing and any change to them executes every notebook again. The pages
are then served on localhost and opened in headless Chromium (Debian's package, driven by
Playwright through its executable path); screenshots go to ``docs/_build/screenshots/``.
"""

import functools
import http.server
import os
import re
import shutil
import subprocess
import sys
import threading

import jupytext
import pytest

import helpers
from helpers import ROOT

pytestmark = pytest.mark.slow

DOCS = ROOT / "docs"
HTML = DOCS / "_build" / "html"
SCREENSHOTS = DOCS / "_build" / "screenshots"
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.py"))
#: The pages opened in the browser: the landing page, one API page with mathematics, one notebook with figures.
PAGES = {"landing": "index.html", "api": "api/backends.html", "notebook": "notebooks/01_quickstart.html"}


def build_site() -> subprocess.CompletedProcess:
    """``make docs`` (quick mode): sphinx-build with warnings as errors, notebooks through the shared cache.

    Built with the environment that runs the tests (``VENV=sys.prefix``, its install taken as done: ``-o``),
    so the test never installs anything, also in a checkout without its own ``.venv``.
    """
    argv = ["make", "-s", "docs", f"VENV={sys.prefix}", "-o", f"{sys.prefix}/bin/.installed"]
    return subprocess.run(argv, cwd=ROOT, capture_output=True, text=True)  # hangs: the suite's timeout


def notebook_cache_path():
    """The jupyter-cache the quick build uses (``docs/notebook_cache.py``, with ``make docs``' environment)."""
    return helpers.notebook_cache().cache_path(quick=True)


def chromium_path() -> str | None:
    """Debian's Chromium, or ``$AIF_CMAB_CHROMIUM``."""
    for candidate in (os.environ.get("AIF_CMAB_CHROMIUM"), "chromium", "chromium-browser"):
        if candidate and shutil.which(candidate):
            return shutil.which(candidate)
    return None


@pytest.fixture(scope="module")
def site():
    done = build_site()
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    warnings = [line for line in done.stderr.splitlines() if "WARNING" in line and "IPKernelApp" not in line]
    assert not warnings, "\n".join(warnings)
    return HTML


def executed_notebook(path):
    """The cached execution of the notebook source ``path`` (KeyError when the build did not execute it)."""
    from jupyter_cache import get_cache

    cache = get_cache(str(notebook_cache_path()))
    record = cache.match_cache_notebook(jupytext.read(path))
    return cache.get_cache_bundle(record.pk).nb


def test_the_site_builds_runs_every_notebook_once_and_renders_in_chromium(site):
    # every notebook ran without an error output, and the figures it draws are in its page
    for path in NOTEBOOKS:
        nb = executed_notebook(path)
        outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
        assert not [o for o in outputs if o.output_type == "error"], path.name
        assert (site / "notebooks" / f"{path.stem}.html").exists(), path.stem
    assert (site / "searchindex.js").stat().st_size > 10_000
    assert (site / "_static" / "mathjax" / "tex-chtml.js").exists()  # MathJax is served from the site
    for page in ("index.html", "api/backends.html", "notebooks/01_quickstart.html", "design.html"):
        html = (site / page).read_text()
        assert "cdn.jsdelivr" not in html and "unpkg.com" not in html and "googleapis" not in html, page
    # the approximation study's pages, written from analysis files at the build (docs/conf.py), with their figures
    from evaluation.approximation_study.study_report import CONDITIONS

    assert "The approximation study across conditions" in (site / "study" / "index.html").read_text()
    for condition in CONDITIONS:
        html = (site / "study" / condition / "ANALYSIS.html").read_text()
        assert "What the numbers support" in html, condition
        images = re.findall(r'<img[^>]+src="([^"]+)"', html)
        assert len(images) == 4 and all((site / "study" / condition / src).resolve().exists() for src in images), (condition, images)

    browser = chromium_path()
    if browser is None and os.environ.get("AIF_CMAB_REQUIRE_BROWSER") == "1":  # CI (.ci/run) never skips
        pytest.fail("no Chromium, and AIF_CMAB_REQUIRE_BROWSER=1: install Debian's package (apt-get install chromium)")
    if browser is None:
        pytest.skip("no Chromium: install Debian's package (apt-get install chromium) or set AIF_CMAB_CHROMIUM to a Chromium binary")
    from playwright.sync_api import sync_playwright

    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(site))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    base = f"http://127.0.0.1:{server.server_address[1]}/"
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    try:
        with sync_playwright() as p:
            chrome = p.chromium.launch(executable_path=browser, args=["--no-sandbox"])
            for name, page_path in PAGES.items():
                page = chrome.new_page(viewport={"width": 1280, "height": 900})
                errors = []
                page.on("console", lambda msg, errors=errors: errors.append(msg.text) if msg.type == "error" else None)
                page.on("pageerror", lambda err, errors=errors: errors.append(str(err)))
                page.goto(base + page_path, wait_until="networkidle")
                if name != "landing" or page.locator("mjx-container").count() == 0:
                    page.wait_for_selector("mjx-container", timeout=120_000)  # MathJax typeset the equations
                assert page.locator("mjx-container").count() > 0, name
                widths = page.eval_on_selector_all("img", "imgs => imgs.map(i => i.naturalWidth)")
                assert all(w > 0 for w in widths), (name, widths)  # every image loaded
                if name == "landing":
                    assert widths, "the landing page shows a figure"
                if name == "notebook":  # the figures the notebook drew are in its page, and loaded
                    drawn = page.eval_on_selector_all(".cell_output img", "imgs => imgs.map(i => i.naturalWidth)")
                    assert drawn and min(drawn) > 0, drawn
                page.screenshot(path=str(SCREENSHOTS / f"{name}.png"), full_page=name == "notebook")  # the notebook with its figure
                assert not errors, (name, errors)
                page.close()
            chrome.close()
    finally:
        server.shutdown()


def test_a_missing_browser_is_found_missing(monkeypatch):
    monkeypatch.setenv("PATH", "")
    monkeypatch.delenv("AIF_CMAB_CHROMIUM", raising=False)
    assert chromium_path() is None


def test_a_notebook_that_raises_fails_the_build_naming_the_notebook_and_the_cell(tmp_path):
    """With the site's notebook settings (read from docs/conf.py), a raising cell stops the build and is named."""
    import runpy

    settings = {k: v for k, v in runpy.run_path(str(DOCS / "conf.py")).items() if k.startswith("nb_")}
    settings["nb_execution_cache_path"] = str(tmp_path / "cache")
    conf = 'extensions = ["myst_nb"]\nexclude_patterns = ["_build", "conf.py"]\n' + "".join(f"{k} = {v!r}\n" for k, v in settings.items())
    (tmp_path / "conf.py").write_text(conf)
    (tmp_path / "index.md").write_text("# Index\n\n```{toctree}\nbroken\n```\n")
    (tmp_path / "broken.py").write_text('# %% [markdown]\n# # Broken\n\n# %%\nx = 1\n\n# %%\nraise ValueError("boom in the second cell")\n')
    sphinx = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(tmp_path), str(tmp_path / "_build")]
    done = subprocess.run(sphinx, capture_output=True, text=True, timeout=600)
    assert done.returncode != 0
    assert "broken.py: WARNING: Executing notebook failed" in done.stderr
    assert 'raise ValueError("boom in the second cell")' in done.stderr
