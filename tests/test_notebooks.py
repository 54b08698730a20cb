"""Every notebook in notebooks/ runs top to bottom headless, on this environment's kernel.

nbclient starts the ``python3`` kernel spec. jupyter_client launches a spec
whose command is plain ``python`` with the running interpreter
(``sys.executable``), and the spec found first is the one in this
environment's ``share/jupyter/kernels``; `test_kernel_is_this_environment`
checks both, so a notebook never runs on some other Python by accident.
"""

from __future__ import annotations

import ast
import asyncio
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
ALLOWED_IMPORTS = {"gesturelab", "numpy", "matplotlib", "IPython"}
TIMEOUT_S = 180


def _notebooks() -> list[Path]:
    return sorted(NOTEBOOKS.glob("*.ipynb"))


def _client(nb, *, cwd: Path):
    return nbclient.NotebookClient(
        nb,
        kernel_name="python3",
        timeout=TIMEOUT_S,
        store_widget_state=True,
        resources={"metadata": {"path": str(cwd)}},
    )


def _run(nb, *, cwd: Path) -> None:
    _client(nb, cwd=cwd).execute()


@pytest.fixture(scope="module")
def executed() -> dict[str, tuple[object, BaseException | None]]:
    """Every notebook, executed once, all at the same time (one kernel each).

    Kernels spend much of their time starting and importing; running them
    side by side keeps the whole set to about the slowest notebook's time.
    """

    async def run_one(path: Path):
        nb = nbformat.read(path, as_version=4)
        try:
            await _client(nb, cwd=path.parent).async_execute()
        except Exception as exc:  # reported by the notebook's own test
            return path.name, (nb, exc)
        return path.name, (nb, None)

    async def run_all():
        return dict(await asyncio.gather(*(run_one(p) for p in _notebooks())))

    return asyncio.run(run_all())


def _code(nb) -> list[str]:
    return [c.source for c in nb.cells if c.cell_type == "code"]


def _imported_roots(source: str) -> set[str]:
    # IPython magics are not Python; drop them before parsing.
    lines = [ln for ln in source.splitlines() if not ln.lstrip().startswith(("%", "!"))]
    tree = ast.parse("\n".join(lines))
    roots = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
    return roots


def test_there_are_numbered_notebooks():
    names = [p.name for p in _notebooks()]
    assert names, f"no notebooks in {NOTEBOOKS}"
    assert all(n[:2].isdigit() and n[2] == "_" for n in names), names


def test_kernel_is_this_environment(tmp_path):
    nb = nbformat.v4.new_notebook(
        cells=[nbformat.v4.new_code_cell("import sys; print(sys.prefix, sys.executable)")]
    )
    _run(nb, cwd=tmp_path)
    prefix, executable = nb.cells[0].outputs[0]["text"].split()
    assert prefix == sys.prefix
    assert Path(executable).resolve() == Path(sys.executable).resolve()


@pytest.mark.parametrize("path", _notebooks(), ids=lambda p: p.name)
def test_notebook_imports_only_the_package_and_never_reads_shared(path):
    nb = nbformat.read(path, as_version=4)
    for source in _code(nb):
        assert "../shared" not in source and "shared_dir" not in source, (
            f"{path.name} reads the shared folder; the product runs without it"
        )
        roots = _imported_roots(source)
        foreign = {r for r in roots - ALLOWED_IMPORTS if r not in sys.stdlib_module_names}
        assert not foreign, f"{path.name} imports {sorted(foreign)}; import from gesturelab"


@pytest.mark.parametrize("path", _notebooks(), ids=lambda p: p.name)
def test_notebook_runs_headless(path, executed):
    nb, error = executed[path.name]
    if error is not None:
        raise error  # a CellExecutionError names the failing cell and its traceback
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            assert out.get("output_type") != "error", out
            if out.get("name") == "stderr":
                assert "Traceback" not in out.get("text", ""), out["text"]
    if any("AvatarView" in s or "Workbench" in s for s in _code(nb)):
        # The widget state saved with the notebook holds the avatar's clip:
        # the animation was built, even though nothing was drawn headless.
        state = nb.metadata["widgets"]["application/vnd.jupyter.widget-state+json"]["state"]
        models = {m["model_name"] for m in state.values()}
        assert {"AnimationClipModel", "QuaternionKeyframeTrackModel"} <= models, sorted(models)
