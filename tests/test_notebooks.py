"""The notebooks under ``notebooks/`` run end to end at the small budget, and are stored stripped.

Each notebook runs in a fresh kernel of *this* interpreter (a kernelspec written to a temporary
folder points at ``sys.executable``, so neither a registered ``python3`` kernel nor ``PATH``
decides which Python runs), with ``HDT_NOTEBOOK_BUDGET=small``, its own empty Minari root and
the notebooks folder as working directory. At the small budget the notebooks write their
figures to a temporary folder, never over the committed ones in ``notebooks/figures/``; the
kernel's temporary folder is the test's own.
"""

import json
import sys
import time
from pathlib import Path

import nbclient
import nbformat
import pytest
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import KernelManager

NOTEBOOKS_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))
FIGURES_DIR = NOTEBOOKS_DIR / "figures"
EXPECTED = {"quickstart.ipynb", "subgoals.ipynb", "wrapper.ipynb"}
KERNEL_NAME = "hdt-agent-test"
CELL_TIMEOUT_S = 300


def test_the_notebooks_are_there():
    assert EXPECTED <= {path.name for path in NOTEBOOKS}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.stem)
def test_notebook_is_stored_without_outputs(path):
    notebook = nbformat.read(path, as_version=4)
    nbformat.validate(notebook)
    dirty = [index for index, cell in enumerate(notebook.cells)
             if cell.cell_type == "code" and (cell.outputs or cell.execution_count is not None)]
    assert not dirty, f"{path.name}: cells {dirty} hold outputs; save the notebook stripped"


def _kernel_manager(folder: Path, env: dict[str, str]) -> KernelManager:
    """A kernel manager whose only kernel runs ipykernel on this interpreter with ``env``."""
    spec_dir = folder / "kernels" / KERNEL_NAME
    spec_dir.mkdir(parents=True)
    (spec_dir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "hdt-agent tests",
        "language": "python",
        "env": env,
    }))
    specs = KernelSpecManager(kernel_dirs=[str(folder / "kernels")], ensure_native_kernel=False)
    return KernelManager(kernel_name=KERNEL_NAME, kernel_spec_manager=specs)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.stem)
def test_notebook_runs_at_small_budget(path, tmp_path):
    notebook = nbformat.read(path, as_version=4)
    env = {"HDT_NOTEBOOK_BUDGET": "small", "MINARI_DATASETS_PATH": str(tmp_path / "minari"),
           "MUJOCO_GL": "egl", "TMPDIR": str(tmp_path / "temp")}  # the kernel's scratch
    (tmp_path / "minari").mkdir()
    (tmp_path / "temp").mkdir()
    km = _kernel_manager(tmp_path, env)
    km.connection_file = str(tmp_path / "kernel.json")  # else a tmp*.json in the temp root
    client = nbclient.NotebookClient(
        notebook, km=km, timeout=CELL_TIMEOUT_S,
        resources={"metadata": {"path": str(NOTEBOOKS_DIR)}})
    committed = {figure: figure.stat().st_mtime_ns for figure in FIGURES_DIR.glob("*")}
    start = time.perf_counter()
    client.execute()  # raises CellExecutionError, naming the cell, on any error
    print(f"{path.name}: {time.perf_counter() - start:.1f} s")
    assert {figure: figure.stat().st_mtime_ns for figure in FIGURES_DIR.glob("*")} == committed, \
        "a small-budget run must not write into notebooks/figures/"
    first = next(cell for cell in notebook.cells if cell.cell_type == "code")
    streams = "".join(out.get("text", "") for out in first.outputs)
    assert "budget small" in streams, streams
