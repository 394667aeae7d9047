"""Results written as soon as they exist, and taken back on a re-run (host side).

A navigation run is many pieces (planners, and each planner's env chunks); each goes to
``<folder>/<name>.json`` with the config it was made under, so that a killed run, or one on
another machine given the folder, goes on where it stopped and never mixes settings.
"""

from __future__ import annotations

import json
from pathlib import Path

from superedge_jax.core.files import write_json


def saved_result(f, name):
  """(result, config) of a result file, or a ValueError naming it when it is unreadable."""
  try:
    saved = json.loads(Path(f).read_text())
    return saved["result"], saved["config"]
  except (json.JSONDecodeError, KeyError, TypeError) as e:
    raise ValueError(f"navigation result {f} is corrupt ({e}); delete it to re-run {name!r}") from e


def _taken(name, cfg, shared_from, complete, adopt, log):
  """The result of ``name`` from the first folder of ``shared_from`` that holds it under ``cfg``
  with its other outputs (or None)."""
  for other in [Path(x) / f"{name}.json" for x in shared_from]:
    if not other.exists():
      continue
    result, saved_cfg = saved_result(other, name)
    if saved_cfg != cfg:
      log(f"{name}: {other} was written with another config; not taken")
    elif not (complete(name) or (adopt is not None and adopt(name, other.parent))):
      log(f"{name}: {other} has no outputs to take along; not taken")
    else:
      log(f"{name}: taken from {other} (written with the same config)")
      return result
  return None


def resumable_results(
    names,
    run,
    resume_dir,
    config,
    shared_from=(),
    shared=lambda name: True,
    log=print,
    complete=lambda name: True,
    adopt=None,
) -> dict:
  """``{name: run(name)}``, each result written atomically to ``resume_dir/<name>.json`` with
  its config (``config``: a dict, or ``config(name) -> dict``) as soon as it exists; names
  already there (for the same config) are loaded, not re-run. A file that is unreadable or
  from another config raises, naming it. A name with ``shared(name)`` missing there is taken
  from the first folder of ``shared_from`` holding it under the same config (and copied into
  ``resume_dir``); one there under another config is passed over, with a note. A name with
  ``complete(name)`` false (its other outputs are missing) is run again whatever is on disk,
  unless it is taken from a ``shared_from`` folder ``D`` and ``adopt(name, D)`` brings those
  outputs over (true once they are complete)."""
  out = {}
  d = Path(resume_dir) if resume_dir else None
  if d is not None:
    d.mkdir(parents=True, exist_ok=True)
  for name in names:
    cfg = config(name) if callable(config) else config
    f = d / f"{name}.json" if d is not None else None
    if f is not None and f.exists():
      result, saved_cfg = saved_result(f, name)
      if saved_cfg != cfg:
        raise ValueError(
            f"navigation result {f} was written with another config; use another resume_dir"
        )
      if complete(name):
        out[name] = result
        continue
    taken = _taken(name, cfg, shared_from, complete, adopt, log) if shared(name) else None
    out[name] = run(name) if taken is None else taken
    if f is not None:
      write_json(f, {"config": cfg, "result": out[name]})
  return out
