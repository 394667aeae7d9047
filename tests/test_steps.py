"""The step runner: a step's folder is keyed by its settings, written whole or not at all,
skipped when done, refused or made again when its settings changed."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from superedge_jax.core import steps


def _writer(calls, text):
  def run(folder, inputs):
    calls.append(folder.name)
    got = {k: (v / "out.txt").read_text() for k, v in inputs.items()}
    (folder / "out.txt").write_text(
        text + "|" + ",".join(f"{k}={v}" for k, v in sorted(got.items()))
    )
    return {"n": len(text)}

  return run


def _program(calls, a_text="a", a_config=None, on_change="refuse"):
  return [
      steps.Step(
          "a",
          _writer(calls, a_text),
          {"lr": 0.1, "sizes": [1, 2]} if a_config is None else a_config,
          on_change=on_change,
      ),
      steps.Step("b", _writer(calls, "b"), {"envs": 4}, reads=("a",)),
  ]


def test_steps_run_in_order_and_a_second_run_skips_them(tmp_path):
  calls, logs = [], []
  res = steps.run_steps(_program(calls), tmp_path, log=logs.append)
  assert calls == [".a.tmp", ".b.tmp"] and res == {"a": {"n": 1}, "b": {"n": 1}}
  assert (tmp_path / "b" / "out.txt").read_text() == "b|a=a|"
  rec = json.loads((tmp_path / "a" / steps.STEP_FILE).read_text())
  assert rec["config"] == {"lr": 0.1, "sizes": [1, 2]} and rec["key"] == steps.key_of(
      rec["config"], {}
  )
  again = steps.run_steps(_program(calls), tmp_path, log=logs.append)
  assert calls == [".a.tmp", ".b.tmp"] and again == res  # nothing re-run
  assert logs[-2].startswith("a: done") and logs[-1].startswith("b: done")
  assert not list(tmp_path.glob(".*.tmp"))


def test_a_changed_slice_is_refused_naming_the_key_or_made_again_by_rule(tmp_path):
  calls = []
  steps.run_steps(_program(calls), tmp_path, log=lambda m: None)
  with pytest.raises(ValueError) as e:
    steps.run_steps(
        _program(calls, a_config={"lr": 0.2, "sizes": [1, 2]}), tmp_path, log=lambda m: None
    )
  msg = str(e.value)
  assert "\n" not in msg and "step 'a'" in msg and "config.lr" in msg and "sizes" not in msg
  logs = []
  rerun = _program(calls, "a2", {"lr": 0.2, "sizes": [1, 2]}, on_change="rerun")
  with pytest.raises(ValueError, match=r"step 'b': .* \(input a\)"):  # b read a: judged again
    steps.run_steps(rerun, tmp_path, log=logs.append)
  assert "config.lr" in logs[0] and "making it again" in logs[0]
  assert (tmp_path / "a" / "out.txt").read_text() == "a2|"


def test_a_folder_not_made_by_a_step_or_a_corrupt_record_is_named(tmp_path):
  (tmp_path / "a").mkdir()
  with pytest.raises(ValueError, match=r"no step.json: not made by a step"):
    steps.run_steps(_program([]), tmp_path, log=lambda m: None)
  (tmp_path / "a" / steps.STEP_FILE).write_text("{not json")
  with pytest.raises(ValueError, match=r"step record .*step.json is corrupt"):
    steps.run_steps(_program([]), tmp_path, log=lambda m: None)


@pytest.mark.parametrize(
    "bad, match",
    [
        ([steps.Step("a", None), steps.Step("a", None)], "unique folder names"),
        ([steps.Step("b", None, reads=("a",))], r"reads \['a'\], which no earlier step makes"),
        ([steps.Step("a", None, on_change="keep")], "on_change must be one of"),
        ([steps.Step(".a", None)], "unique folder names"),
    ],
)
def test_a_bad_step_list_is_one_error(bad, match, tmp_path):
  with pytest.raises(ValueError, match=match):
    steps.run_steps(bad, tmp_path)


def test_changed_keys_are_dotted_paths():
  assert steps.changed_keys({"a": {"b": 1, "c": 2}, "d": 3}, {"a": {"b": 1, "c": 5}, "e": 3}) == [
      "a.c",
      "d",
      "e",
  ]
  assert steps.changed_keys(1, 2) == ["(the whole slice)"] and steps.changed_keys([1], [1]) == []


KILLED = """
import sys, time
from pathlib import Path
from superedge_jax.core import steps
def slow(folder, inputs):
  (folder / "half.txt").write_text("half")
  Path(sys.argv[2]).write_text("started")
  time.sleep(60)
steps.run_steps([steps.Step("a", lambda f, i: (f / "out.txt").write_text("a") and None, {"x": 1}),
                 steps.Step("b", slow, {"y": 2}, reads=("a",))], sys.argv[1], log=lambda m: None)
"""


def test_a_run_killed_inside_a_step_leaves_no_half_folder_and_resumes(tmp_path):
  root, flag = tmp_path / "root", tmp_path / "started"
  proc = subprocess.Popen(
      [sys.executable, "-c", KILLED, str(root), str(flag)],
      env={**os.environ, "JAX_PLATFORMS": "cpu"},
  )
  t0 = time.time()
  while not flag.exists() and time.time() - t0 < 60:
    time.sleep(0.05)
  assert flag.exists(), "the killed run never reached its second step"
  os.kill(proc.pid, signal.SIGKILL)
  proc.wait()
  assert (root / "a" / steps.STEP_FILE).exists() and not (root / "b").exists()
  assert (root / ".b.tmp" / "half.txt").exists()  # what the killed step had written
  calls = []
  done = [
      steps.Step("a", _writer(calls, "never"), {"x": 1}),
      steps.Step("b", _writer(calls, "b"), {"y": 2}, reads=("a",)),
  ]
  steps.run_steps(done, root, log=lambda m: None)
  assert calls == [".b.tmp"]  # a was finished before the kill: only b runs
  assert sorted(p.name for p in (root / "b").iterdir()) == ["out.txt", "step.json"]
  assert not (root / ".b.tmp").exists() and (root / "b" / "out.txt").read_text() == "b|a=a"


def test_a_resuming_step_goes_on_in_its_folder_under_the_same_key_only(tmp_path):
  seen = []

  def long(folder, inputs):  # writes as it goes: one part per call, fails after the first
    done = sorted(p.name for p in folder.glob("part*"))
    seen.append(done)
    (folder / f"part{len(done)}").write_text("x")
    if len(done) == 0:
      raise RuntimeError("cut")

  prog = lambda cfg, resumes=True: [steps.Step("a", long, cfg, resumes=resumes)]
  with pytest.raises(RuntimeError):
    steps.run_steps(prog({"n": 1}), tmp_path, log=lambda m: None)
  logs = []
  steps.run_steps(prog({"n": 1}), tmp_path, log=logs.append)
  assert seen == [[], ["part0"]] and "going on" in logs[0]
  assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["part0", "part1", "step.json"]
  with pytest.raises(RuntimeError):  # b's first part, begun under b's key
    steps.run_steps(
        prog({"n": 1}) + [steps.Step("b", long, {"m": 1}, resumes=True)],
        tmp_path,
        log=lambda m: None,
    )
  (tmp_path / ".b.tmp" / steps.BEGUN_FILE).write_text('{"key": "elsewhere"}')
  with pytest.raises(RuntimeError):
    steps.run_steps(
        prog({"n": 1}) + [steps.Step("b", long, {"m": 1}, resumes=True)],
        tmp_path,
        log=lambda m: None,
    )
  assert seen[-1] == []  # its part0 of the other key was removed first
