"""Files written so that a killed run leaves the old one or the new one, never half of one."""

from __future__ import annotations

import json
import os


def write_json(path, obj, default=None) -> None:
  """Writes ``obj`` as JSON atomically (a temporary file, then a rename). ``default`` as in
  ``json.dump``."""
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
  tmp = f"{path}.tmp"
  with open(tmp, "w") as f:
    json.dump(obj, f, indent=2, default=default)
  os.replace(tmp, path)
