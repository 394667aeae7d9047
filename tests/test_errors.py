"""Every entry point's error edge: a bad setting or input ends the script in one line naming the
key or path, with exit status 2 (``experiments.common.guarded``; the ``superedge`` CLI's own)."""

import pytest
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _run_all(cases):
  env = dict(os.environ, JAX_PLATFORMS="cpu")
  env.pop("SUPEREDGE_TRACEBACK", None)
  r = subprocess.run(
      [sys.executable, str(ROOT / "tests" / "help_runner.py"), "--args", json.dumps(cases)],
      cwd=ROOT,
      env=env,
      capture_output=True,
      text=True,
      timeout=900,
  )
  assert r.returncode == 0, r.stderr[-2000:]
  return [json.loads(line) for line in r.stdout.splitlines() if line.startswith("{")]


@pytest.mark.slow
def test_bad_inputs_end_in_one_line_and_exit_status_2(tmp_path):
  a_file = tmp_path / "a_file"
  a_file.write_text("x")
  empty = tmp_path / "empty"
  empty.mkdir()
  cases = [  # (module, args, what the one line must name)
      ("experiments.navigate", [f"--config.classifier={tmp_path}/missing"], "missing"),
      ("experiments.navigate", ["--config.classifier=x", "--config.envs=-3"], "envs"),
      (
          "experiments.navigate",
          ["--config.classifier=x", "--config.judgement=forever"],
          "judgement",
      ),
      ("experiments.navigate", ["--config.nope=1"], "nope"),
      ("experiments.navigate", ["--config.classifier=x", f"--config.out={empty}"], "config.out"),
      (
          "experiments.train_classifier",
          [
              "--config.data.source=dataset",
              f"--config.data.train_path={empty}",
              f"--config.data.test_path={empty}",
          ],
          str(empty),
      ),
      ("experiments.collect", [f"--config.out={a_file}/ds", "--config.num_chunks=1"], "a_file"),
      ("experiments.collect", [f"--config.out={a_file}"], "config.out"),
      (
          "experiments.navigate",
          ["--config.classifier=x", "--config.give_up_after=-1"],
          "give_up_after",
      ),
      ("benchmarks.bench_superedge_plan", [], "classifier"),
      ("superedge_jax.pipeline.cli", ["--config.collect.terrain=nope"], "nope"),
  ]
  results = _run_all([[m, a] for m, a, _ in cases])
  assert [r["module"] for r in results] == [m for m, _, _ in cases]
  bad = []
  for (m, a, name), r in zip(cases, results):
    lines = [line for line in r["output"].strip().splitlines() if "error" in line.lower()]
    tail = r["output"].strip().splitlines()[-1:] if r["output"].strip() else [""]
    if (
        r["returncode"] != 2
        or len(lines) != 1
        or name not in lines[0]
        or "Traceback" in r["output"]
    ):
      bad.append(f"{m} {a}: exit {r['returncode']}, last line {tail}\n{r['output'][-800:]}")
  assert not bad, "\n\n".join(bad)
