"""Every notebook in notebooks/ runs, top to bottom, on a tiny sweep this module makes itself.

The sweep runs in this process (``run_sweep(on_ray=False)``, the code path a Ray task runs),
so no Ray head is needed here; the notebooks read its store through ``VOAR_STORE``.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
DEMO = ROOT / "jobs" / "demo-mill.toml"


@pytest.fixture(scope="module")
def sweep_store(tmp_path_factory):
    from voar.jobs.sweep import load_sweep, run_sweep

    tmp = tmp_path_factory.mktemp("nb")
    store = tmp / "store"
    # Two photo counts (the trade-off), two seeds at one of them (the spread), 1 and 2 islands
    # (convergence, islands against wall time), migration every 4 generations; the thesis'
    # random start, so a run is its search (the greedy seed would take longer than it).
    (tmp / "tiny.toml").write_text(
        f"""[sweep]
name = "nb"
job = "{DEMO}"
mode = "list"
set = ["site.cell_m=3", "optimizer.generations=12", "optimizer.migration_interval=4", 'optimizer.init="random"', 'store.path="{store}"']

[vary]
network.photos = [20, 20, 30]
optimizer.seed = [1, 2, 1]
optimizer.islands = [2, 1, 2]
"""
    )
    report = run_sweep(load_sweep(tmp / "tiny.toml"), on_ray=False)
    assert report["ok"] == 3, report
    return store


def test_there_are_notebooks_and_they_carry_no_outputs():
    assert {p.name for p in NOTEBOOKS} >= {"runs-overview.ipynb", "convergence.ipynb"}
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        nbformat.validate(nb)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert not cell.outputs and cell.execution_count is None, f"{path.name} is committed with outputs"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_a_notebook_runs_on_the_sweep(path, sweep_store, monkeypatch):
    monkeypatch.setenv("VOAR_STORE", str(sweep_store))
    monkeypatch.setenv("VOAR_SWEEP", "nb")
    nb = nbformat.read(path, as_version=4)
    # Raises CellExecutionError, with the cell and its traceback, if any cell fails.
    NotebookClient(nb, timeout=180, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert sum("image/png" in o.get("data", {}) for o in outputs) >= 2, "each notebook draws its figures"
    text = "".join(o.get("text", "") for o in outputs) + "".join(str(o.get("data", {}).get("text/plain", "")) for o in outputs)
    assert f"store {sweep_store.resolve()}, sweep nb" in text
