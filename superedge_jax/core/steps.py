"""One way to resume: a program as a list of steps, each an artifact folder keyed by its settings.

A :class:`Step` is its slice of the config (any JSON value) and the earlier steps it reads; its
``run(folder, inputs)`` writes its artifacts into ``folder``. :func:`run_steps` gives each step
the folder ``<root>/<name>``, keyed by a hash of its slice and of its inputs' keys:

- a folder holding ``step.json`` with the same key is done, and the step is skipped;
- a folder made under another key is refused, naming the settings that changed (``on_change=
  "refuse"``, the default: its artifacts cost compute), or removed and made again
  (``"rerun"``), said in one line either way;
- a step's artifacts are written into ``<root>/.<name>.tmp`` and renamed into place with
  ``step.json`` only once ``run`` returns, so that a killed run leaves a finished folder or
  none, never half of one. A leftover temporary folder is removed before the step runs again,
  unless the step ``resumes`` (a long one that writes as it goes, as the main job does) and the
  folder was begun under the same key: then ``run`` is handed it to go on.

A changed step changes the keys of the steps that read it, so they are re-judged too.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from superedge_jax.core import sections

STEP_FILE = "step.json"
BEGUN_FILE = "step.begun.json"  # in a temporary folder: the key it was begun under
ON_CHANGE = ("refuse", "rerun")


@dataclasses.dataclass(frozen=True)
class Step:
  """One step of a program: ``run(folder, inputs)`` writes its artifacts into ``folder``
  (``inputs``: ``{name: folder}`` of the steps named in ``reads``) and may return a JSON value,
  kept in ``step.json`` as the step's result."""

  name: str
  run: Callable[[Path, Mapping[str, Path]], Any]
  config: Any = None  # its slice of the config: what its artifacts depend on (JSON)
  reads: Sequence[str] = ()
  on_change: str = "refuse"
  resumes: bool = False  # a killed run's temporary folder is handed back to ``run`` (same key)


def key_of(config, input_keys: Mapping[str, str]) -> str:
  """The hash of a step's slice and its inputs' keys (canonical JSON, sorted keys)."""
  blob = json.dumps({"config": config, "inputs": dict(sorted(input_keys.items()))}, sort_keys=True)
  return hashlib.sha256(blob.encode()).hexdigest()[:16]


def changed_keys(old, new) -> list:
  """The dotted keys at which two JSON values differ (the whole value where not both dicts)."""
  if isinstance(old, dict) and isinstance(new, dict):
    return [k for k, _, _ in sections.flat_changes(old, new)]
  return [] if old == new else ["(the whole slice)"]


def read_step(folder: Path) -> dict | None:
  """A finished step folder's record (``key``, ``config``, ``inputs``, ``result``), or None."""
  f = Path(folder) / STEP_FILE
  if not f.exists():
    return None
  try:
    return json.loads(f.read_text())
  except json.JSONDecodeError as e:
    raise ValueError(
        f"step record {f} is corrupt ({e}); delete {folder} to make it again"
    ) from None


def _check(steps: Sequence[Step]):
  seen = set()
  for s in steps:
    if s.on_change not in ON_CHANGE:
      raise ValueError(
          f"step {s.name!r}: on_change must be one of {ON_CHANGE}, got {s.on_change!r}"
      )
    if s.name in seen or not s.name or "/" in s.name or s.name.startswith("."):
      raise ValueError(f"step names must be unique folder names; got {s.name!r}")
    missing = [r for r in s.reads if r not in seen]
    if missing:
      raise ValueError(f"step {s.name!r} reads {missing}, which no earlier step makes")
    seen.add(s.name)


def run_steps(steps: Sequence[Step], root, log=print) -> dict:
  """Runs the steps in order under ``root`` (see the module doc); ``{name: result}``."""
  _check(steps)
  root = Path(root)
  root.mkdir(parents=True, exist_ok=True)
  keys, results = {}, {}
  for s in steps:
    inputs = {r: root / r for r in s.reads}
    key = key_of(s.config, {r: keys[r] for r in s.reads})
    dst, tmp = root / s.name, root / f".{s.name}.tmp"
    rec = read_step(dst) if dst.exists() else None
    if rec is not None and rec.get("key") == key:
      log(f"{s.name}: done ({dst}, key {key})")
      keys[s.name], results[s.name] = key, rec.get("result")
      continue
    if dst.exists():
      said = _why(rec, s.config, {r: keys[r] for r in s.reads})
      if s.on_change == "refuse":
        raise ValueError(
            f"step {s.name!r}: {dst} was made under other settings ({said}); use another root, "
            f"or delete it to make it again"
        )
      log(f"{s.name}: {dst} was made under other settings ({said}); making it again")
      shutil.rmtree(dst)
    begun = _begun_key(tmp)
    if not (s.resumes and begun == key):
      shutil.rmtree(tmp, ignore_errors=True)  # a killed run's half-made folder
    elif begun is not None:
      log(f"{s.name}: going on in {tmp} (begun under the same key)")
    tmp.mkdir(parents=True, exist_ok=True)
    (tmp / BEGUN_FILE).write_text(json.dumps({"key": key}))
    result = s.run(tmp, inputs)
    (tmp / BEGUN_FILE).unlink()
    record = {
        "key": key,
        "config": s.config,
        "inputs": {r: keys[r] for r in s.reads},
        "result": result,
    }
    (tmp / STEP_FILE).write_text(json.dumps(record, indent=2, default=str))
    os.replace(tmp, dst)
    log(f"{s.name}: made ({dst}, key {key})")
    keys[s.name], results[s.name] = key, result
  return results


def _begun_key(tmp: Path):
  try:
    return json.loads((tmp / BEGUN_FILE).read_text())["key"]
  except (OSError, ValueError, KeyError, TypeError):
    return None


def _why(rec, config, input_keys) -> str:
  """What differs between a folder's record and a step's settings, in a few words."""
  if rec is None:
    return f"no {STEP_FILE}: not made by a step"
  old_inputs = rec.get("inputs", {})
  said = [
      "its config" if k == "(the whole slice)" else f"config.{k}"
      for k in changed_keys(rec.get("config"), config)
  ]
  said += [
      f"input {r}"
      for r in sorted(set(old_inputs) | set(input_keys))
      if old_inputs.get(r) != input_keys.get(r)
  ]
  return ", ".join(said) or "another key"
