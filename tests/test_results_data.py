"""Every headline figure comes from a data file: each row of the README's results table and of
docs/results.md's summary table names a JSON under docs/data/, which says where and how it was
measured (device, date, commit, command), and every number in the row's figure cell is one of
that file's values as shown (rounded to the digits printed, a share as a percentage too)."""

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NUMBER = re.compile(r"(?<![\d.A-Za-wyz_])-?\d[\d,]*(?:\.\d+)?(?:[Mk](?![a-zA-Z]))?")
SCALE = {"M": 1e6, "k": 1e3}
LINK = re.compile(r"\((docs/data/[^)\s]+\.json|data/[^)\s]+\.json)\)")
PROVENANCE = ("device", "date", "commit", "command")


def table_rows(text: str, heading: str) -> list:
  """The rows (dicts by column name) of the first Markdown table after ``heading``."""
  at = text.index(heading)
  lines = text[at:].splitlines()[1:]
  start = next(i for i, line in enumerate(lines) if line.startswith("|"))
  table = []
  for line in lines[start:]:
    if not line.startswith("|"):
      break
    table.append([c.strip() for c in line.strip().strip("|").split("|")])
  head, rows = table[0], table[2:]
  return [dict(zip(head, r)) for r in rows]


def numbers_of(obj) -> list:
  """Every number in a JSON value, at any depth (booleans aside)."""
  if isinstance(obj, bool):
    return []
  if isinstance(obj, (int, float)):
    return [float(obj)]
  if isinstance(obj, dict):
    return [x for v in obj.values() for x in numbers_of(v)]
  if isinstance(obj, list):
    return [x for v in obj for x in numbers_of(v)]
  return []


def shown_as(token: str, values) -> bool:
  """``token`` (as printed: "0.894", "1,024", "43.3", "1.19M") is one of ``values`` rounded to
  the digits it shows, or one of them as a percentage."""
  scale = SCALE.get(token[-1], 1.0)
  token = token.rstrip("Mk")
  x = float(token.replace(",", "")) * scale
  digits = len(token.split(".")[1]) if "." in token else 0
  tol = 0.5 * 10**-digits * scale + 1e-9
  return any(abs(v - x) <= tol or abs(100 * v - x) <= tol for v in values)


def provenance_of(data: dict) -> dict:
  """The provenance keys found at the top of a data file or in every one of its sections."""
  found = {k: data[k] for k in PROVENANCE if k in data}
  for v in data.values():
    if isinstance(v, dict):
      found.update({k: v[k] for k in PROVENANCE if k in v and k not in found})
  return found


def check_rows(rows, where: str, base: Path):
  assert rows, f"{where}: no rows"
  for row in rows:
    what = row.get("what", "?")
    links = LINK.findall(row.get("data", ""))
    assert links, f"{where}, row {what!r}: no data file (docs/data/*.json) in its data column"
    path = base / links[0]
    assert path.exists(), f"{where}, row {what!r}: {path} does not exist"
    data = json.loads(path.read_text())
    missing = [k for k in PROVENANCE if k not in provenance_of(data)]
    assert not missing, f"{where}, row {what!r}: {path.name} lacks {missing}"
    values = numbers_of(data)
    for token in NUMBER.findall(row["figure"]):
      assert shown_as(
          token, values
      ), f"{where}, row {what!r}: the figure {token} is not a value of {path.name}"


def test_readme_results_come_from_data_files():
  check_rows(table_rows((ROOT / "README.md").read_text(), "## Results"), "README.md", ROOT)


def test_results_summary_comes_from_data_files():
  text = (ROOT / "docs" / "results.md").read_text()
  check_rows(table_rows(text, "## Summary"), "docs/results.md", ROOT / "docs")


def test_the_check_sees_a_figure_that_is_not_in_the_file(tmp_path):
  (tmp_path / "docs" / "data").mkdir(parents=True)
  data = {"device": "cpu", "date": "2026-12-25", "commit": "abc", "command": "x", "auc": 0.8943}
  (tmp_path / "docs" / "data" / "a.json").write_text(json.dumps(data))
  good = (
      "| what | figure | data |\n| --- | --- | --- |\n| m | AUC 0.894 | [a](docs/data/a.json) |\n"
  )
  check_rows(table_rows("## Results\n" + good, "## Results"), "t", tmp_path)
  bad = good.replace("0.894", "0.897")
  with pytest.raises(AssertionError, match="the figure 0.897 is not a value of a.json"):
    check_rows(table_rows("## Results\n" + bad, "## Results"), "t", tmp_path)
  assert shown_as("89.4", [0.8943]) and shown_as("1,024", [1024]) and not shown_as("0.9", [0.8])
  assert shown_as("1.19M", [1186495.0]) and not shown_as("1.2M", [1.1e6])
  assert NUMBER.findall("x0.26 [0.21, 0.32], 1.19M steps/s, -0.001") == [
      "0.26",
      "0.21",
      "0.32",
      "1.19M",
      "-0.001",
  ]
  del data["commit"]
  (tmp_path / "docs" / "data" / "a.json").write_text(json.dumps(data))
  with pytest.raises(AssertionError, match=r"lacks \['commit'\]"):
    check_rows(table_rows("## Results\n" + good, "## Results"), "t", tmp_path)


def test_the_documents_keep_their_sizes():
  """The front page and the two documents hold current figures only (history lives in git)."""
  limits = {"README.md": 12_500, "docs/results.md": 30_000, "docs/benchmarks.md": 15_000}
  for name, limit in limits.items():
    n = len((ROOT / name).read_text())
    assert n <= limit, f"{name} is {n} characters; at most {limit}"
