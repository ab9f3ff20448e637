"""Every notebook under notebooks/ executes top to bottom without error (nbclient).

The kernel is ``python3`` of this interpreter's environment: jupyter_client starts a kernel
spec whose command is ``python`` with ``sys.executable``, so the venv's packages are used. The
venv needs that kernel spec (``.venv/bin/python -m ipykernel install --sys-prefix``); the test
is skipped with that hint when it is missing. Notebooks are stored without outputs; the test
also checks that, so the repository never carries stale results.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
CELL_TIMEOUT_S = 120
NOTEBOOK_BUDGET_S = 60.0


def _kernel_available(name: str = "python3") -> bool:
    from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel

    try:
        KernelSpecManager().get_kernel_spec(name)
    except NoSuchKernel:
        return False
    return True


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_executes(path: Path, tmp_path: Path) -> None:
    if not _kernel_available():
        pytest.skip("no 'python3' kernel spec: run `.venv/bin/python -m ipykernel install --sys-prefix`")
    nb = nbformat.read(path, as_version=4)
    stored = [c for c in nb.cells if c.cell_type == "code" and (c.get("outputs") or c.get("execution_count"))]
    assert not stored, f"{path.name} is stored with outputs in {len(stored)} cell(s): clear them"
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"}
    client = nbclient.NotebookClient(
        nb, timeout=CELL_TIMEOUT_S, kernel_name="python3", allow_errors=False,
        resources={"metadata": {"path": str(tmp_path)}},
    )
    t0 = time.perf_counter()
    try:
        client.execute(cwd=str(ROOT / "notebooks"), env=env)
    except nbclient.exceptions.CellExecutionError as err:  # names the cell and the traceback
        pytest.fail(f"{path.name}: a cell raised:\n{err}")
    wall = time.perf_counter() - t0
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    assert all(c.get("execution_count") for c in nb.cells if c.cell_type == "code")
    assert wall < NOTEBOOK_BUDGET_S, f"{path.name} took {wall:.1f} s (budget {NOTEBOOK_BUDGET_S} s)"
