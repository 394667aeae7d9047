"""Files written so that a killed run leaves the old one or the new one, never half of one."""

from __future__ import annotations

import json
import os


def write_text(path, text: str) -> None:
  """Writes ``text`` atomically (a temporary file, then a rename), making the folder."""
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
  tmp = f"{path}.tmp"
  with open(tmp, "w", newline="") as f:
    f.write(text)
  os.replace(tmp, path)


def write_json(path, obj, default=None) -> None:
  """Writes ``obj`` as JSON atomically (:func:`write_text`). ``default`` as in ``json.dump``."""
  write_text(path, json.dumps(obj, indent=2, default=default))
