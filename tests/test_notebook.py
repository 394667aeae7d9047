"""The example notebook runs on CPU (its code cells, in order, in one namespace)."""

import pytest
import json
from pathlib import Path

NB = Path(__file__).resolve().parent.parent / "experiments" / "notebooks" / "quickstart.ipynb"


@pytest.mark.slow
def test_quickstart_notebook_runs():
  cells = [c for c in json.loads(NB.read_text())["cells"] if c["cell_type"] == "code"]
  ns = {}
  for c in cells:
    exec(compile("".join(c["source"]), f"{NB.name}:cell", "exec"), ns)
  assert int(ns["mem"].count) > 0 and bool(ns["plans"].found.all())
  assert ns["fields"].heights.shape == (4, 16, 16)
