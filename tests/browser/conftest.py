"""Fixtures for the real-browser tests: a JupyterLab server and headless chromium.

Both are started once per module. Chromium is Debian's (/usr/bin/chromium,
installed by ``./dev test``); the tests skip when it or Playwright is absent,
and are deselected with ``-m "not browser"``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import harness

# Another folder of notebooks with the same names can be tried in their place.
NOTEBOOKS = Path(os.environ.get("GESTURELAB_NOTEBOOKS_DIR", harness.PROJECT_ROOT / "notebooks"))


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    if not harness.CHROMIUM.exists():
        pytest.skip(f"{harness.CHROMIUM} not installed (./dev test installs it)")
    work = tmp_path_factory.mktemp("lab")
    with harness.running_lab(work, notebooks=sorted(NOTEBOOKS.glob("0[12]_*.ipynb"))) as server:
        yield server


@pytest.fixture(scope="module")
def browser_context(lab, tmp_path_factory):
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as pw:
        context = harness.launch_chromium(pw, tmp_path_factory.mktemp("chromium-profile"))
        try:
            yield context
        finally:
            context.close()


@pytest.fixture(scope="module")
def shots_dir(tmp_path_factory) -> Path:
    """Screenshots, kept for a person to look at (the path is printed; ``-s`` shows it)."""
    out = tmp_path_factory.mktemp("shots")
    print(f"\nbrowser screenshots in {out}")
    return out
