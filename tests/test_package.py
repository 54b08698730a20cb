"""The core imports with no widget stack and no pyserial installed."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

CORE_MODULES = [
    "gesturelab",
    "gesturelab.quat",
    "gesturelab.motion",
    "gesturelab.synthesis",
    "gesturelab.ink",
    "gesturelab.ink_io",
    "gesturelab.features",
    "gesturelab.calibration",
    "gesturelab.recognition",
    "gesturelab.mapping",
    "gesturelab.profile",
    "gesturelab.pipeline",
    "gesturelab.skeleton",
    "gesturelab.library",
    "gesturelab.data",
    "gesturelab.bvh",
    "gesturelab.checks",
    "gesturelab.joints",
    "gesturelab.capture",
    "gesturelab.tracker.protocol",
    "gesturelab.tracker.emulator",
    "gesturelab.tracker.recording",
]
ABSENT = ["ipywidgets", "ipycanvas", "pythreejs", "anywidget", "matplotlib", "serial", "IPython"]


def test_core_imports_without_jupyter_or_pyserial():
    # A None entry in sys.modules makes `import x` raise ImportError, as if
    # the package were not installed.
    code = "\n".join(
        [
            "import sys",
            *(f"sys.modules[{name!r}] = None" for name in ABSENT),
            *(f"import {mod}" for mod in CORE_MODULES),
            "import gesturelab",
            "lib = gesturelab.load_library()",
            "print(sorted(lib.gestures))",
        ]
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert "wave" in out.stdout


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_widgets_only_in_display_and_serial_only_in_the_port():
    package = Path(__file__).resolve().parents[1] / "gesturelab"
    widgets = {"ipywidgets", "ipycanvas", "pythreejs", "anywidget", "matplotlib", "IPython"}
    offenders = []
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package).as_posix()
        found = _imports(path)
        if not rel.startswith("display/") and found & widgets:
            offenders.append(f"{rel} imports {sorted(found & widgets)}")
        if rel != "tracker/port.py" and "serial" in found:
            offenders.append(f"{rel} imports serial")
    assert offenders == []
