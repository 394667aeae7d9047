"""What each config key means, read from the comments beside its definition: a config
dataclass's field (``name: type = default  # what it sets``, or a comment line just above it)
or a ``get_config`` function's assignment (``c.name = value  # ...``, ``"name": value,  # ...``).
Scripts' ``--help`` prints them beside the keys, so that a key has one meaning in one place.
"""

from __future__ import annotations

import inspect
import io
import re
import tokenize

_FIELD = re.compile(r"^\s*(\w+)\s*:\s*[^=#]+(?:=[^#]*)?$")
_ASSIGN = re.compile(r"""^\s*(?:\w+\.)+(\w+)\s*=[^=]|^\s*["'](\w+)["']\s*:|^\s*(\w+)=[^=]""")


def _comment_lines(source: str):
  """``{line number: (code before the comment, comment)}`` of a source text."""
  out, lines = {}, source.splitlines()
  try:
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
      if tok.type == tokenize.COMMENT:
        row, col = tok.start
        out[row] = (lines[row - 1][:col], tok.string.lstrip("#").strip())
  except (tokenize.TokenError, IndentationError):
    pass
  return out, lines


def meanings_of(obj) -> dict:
  """``{key: meaning}`` from the comments in ``obj``'s source (a dataclass or a function)."""
  try:
    source = inspect.getsource(obj)
  except (OSError, TypeError):
    return {}
  comments, lines = _comment_lines(source)
  out = {}
  for i, line in enumerate(lines, start=1):
    code, text = comments.get(i, (line, None))
    m = _FIELD.match(code) or _ASSIGN.match(code)
    if not m:
      continue
    name = next(g for g in m.groups() if g)
    if text is None:  # the block of comment lines just above
      block, j = [], i - 1
      while j in comments and not comments[j][0].strip():
        block.insert(0, comments[j][1])
        j -= 1
      text = " ".join(block) or None
    if text and name not in out:
      out[name] = one_line(text)
  return out


def one_line(text: str, width: int = 110) -> str:
  """``text`` cut to ``width`` characters at a word, with an ellipsis where cut."""
  text = " ".join(text.split())
  if len(text) <= width:
    return text
  return text[: text.rfind(" ", 0, width - 3)] + " ..."


def meanings(sections: dict, top=()) -> dict:
  """``{dotted key: meaning}``: each section's keys from its classes (``{section: [objects]}``,
  "" for the top level), then the top level's from ``top``."""
  out = {}
  for obj in top:
    out.update({k: v for k, v in meanings_of(obj).items() if k not in out})
  for sec, objs in sections.items():
    for obj in objs:
      for k, v in meanings_of(obj).items():
        out.setdefault(f"{sec}.{k}" if sec else k, v)
  return out
