"""Config dataclass <-> ConfigDict section, for every stage.

Each stage's frozen dataclass is the source of its keys and defaults; the config files and
the scripts' ``--config.<key>`` overrides work on ConfigDict sections. :func:`to_section`
makes the section of a dataclass (a nested dataclass field as a subsection) and
:func:`from_section` reads one back: unknown keys raise one ``ValueError`` naming the key and
the known ones, lists become tuples, nested sections become their dataclasses, and a field's
parser (``parse``) turns a user's string (a comma list, say) into the field's value. Keys the
section does not hold keep the dataclass's defaults."""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Iterable, Mapping, Optional

import ml_collections


def _nested_types(cls) -> dict:
  """{field name: dataclass type} of ``cls``'s fields whose default is a dataclass."""
  out = {}
  for f in dataclasses.fields(cls):
    d = f.default
    if d is dataclasses.MISSING and f.default_factory is not dataclasses.MISSING:
      d = f.default_factory()
    if dataclasses.is_dataclass(d):
      out[f.name] = type(d)
  return out


def to_dict(obj, exclude: Iterable[str] = ()) -> dict:
  """A dataclass instance's fields as a plain dict (nested dataclasses as dicts, tuples kept),
  without the ``exclude`` fields."""
  skip = set(exclude)
  out = {}
  for f in dataclasses.fields(obj):
    if f.name in skip:
      continue
    v = getattr(obj, f.name)
    out[f.name] = to_dict(v) if dataclasses.is_dataclass(v) else v
  return out


def to_section(obj, exclude: Iterable[str] = (), **extra) -> ml_collections.ConfigDict:
  """The ConfigDict section of a dataclass instance: every field but ``exclude`` at the
  instance's value (a nested dataclass as a subsection), plus the ``extra`` keys."""
  return ml_collections.ConfigDict({**to_dict(obj, exclude), **extra})


def _value(v):
  if isinstance(v, list):
    return tuple(_value(x) for x in v)
  return v


def from_section(
    cls,
    section,
    where: str = "config",
    parse: Optional[Mapping[str, Callable[[Any], Any]]] = None,
    ignore: Iterable[str] = (),
    rename: Optional[Mapping[str, str]] = None,
    **fixed,
):
  """``cls`` from a section (a ConfigDict or a mapping) named ``where`` in messages. Unknown
  keys (beside ``ignore``) raise one ValueError naming ``where.key`` and the known keys; a
  list becomes a tuple; a nested dataclass field reads its subsection the same way;
  ``parse[key]`` converts that key's value (its ValueError is reported under the key);
  ``fixed`` keys are set as given (and need not be in the section); ``rename`` maps a section
  key to the field it sets where the two differ (``risk_weights`` -> ``risk_weight``), the
  parser then keyed by the section's name."""
  d = dict(section.to_dict() if hasattr(section, "to_dict") else section)
  for k in ignore:
    d.pop(k, None)
  rename = dict(rename or {})
  names = [f.name for f in dataclasses.fields(cls) if f.name not in rename.values()] + list(rename)
  bad = sorted(set(d) - set(names))
  if bad:
    raise ValueError(f"unknown config key {where}.{bad[0]}; known: {sorted(names)}")
  nested = _nested_types(cls)
  parse = dict(parse or {})
  kw = {}
  for k, v in d.items():
    if k in nested and v is not None and not dataclasses.is_dataclass(v):
      v = from_section(nested[k], v, f"{where}.{k}")
    elif k in parse:
      try:
        v = parse[k](v)
      except (TypeError, ValueError) as e:
        raise ValueError(f"{where}.{k}={v!r}: {e}") from None
    else:
      v = _value(v)
    kw[rename.get(k, k)] = v
  kw.update(fixed)
  return cls(**kw)


def comma_list(cast: Callable = str, min_items: int = 0) -> Callable[[Any], tuple]:
  """A parser for a comma-separated string (or a sequence) into a tuple of ``cast`` values,
  at least ``min_items`` of them; empty items are dropped."""
  what = f"a comma list of {cast.__name__} values" + (
      f", at least {min_items}" if min_items else ""
  )

  def parse(v):
    items = v if isinstance(v, (list, tuple)) else str(v).split(",")
    try:
      out = tuple(cast(x.strip() if isinstance(x, str) else x) for x in items if str(x).strip())
    except ValueError:
      raise ValueError(f"must be {what}") from None
    if len(out) < min_items:
      raise ValueError(f"must be {what}")
    return out

  return parse


def flat_changes(old: Mapping, new: Mapping) -> list:
  """``[(dotted key, old value, new value)]`` of every leaf where two nested dicts differ, in
  key order; a key on one side only counts, with ``None`` for the missing value."""

  def flat(d, pre=""):
    out = {}
    for k, v in d.items():
      if isinstance(v, dict):
        out.update(flat(v, f"{pre}{k}."))
      else:
        out[f"{pre}{k}"] = v
    return out

  a, b = flat(old), flat(new)
  return [(k, a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
