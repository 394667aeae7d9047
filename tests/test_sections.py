"""core.sections: a stage's config dataclass and its ConfigDict section, both ways."""

import dataclasses

import pytest

from superedge_jax.core import sections
from superedge_jax.pipeline import presets
from superedge_jax.rollout import collect


@dataclasses.dataclass(frozen=True)
class Inner:
  size: int = 3
  scale: float = 0.5


@dataclasses.dataclass(frozen=True)
class Outer:
  name: str
  ranges: tuple = (1.0, 2.0)
  inner: Inner = Inner()
  weights: tuple = (4.0,)


def test_round_trip_of_a_nested_dataclass():
  o = Outer("a", ranges=(0.5,), inner=Inner(7, 0.25))
  s = sections.to_section(o)
  assert s.inner.size == 7 and s.ranges == (0.5,)
  assert sections.from_section(Outer, s) == o
  # lists (a JSON file's) become tuples, a missing key keeps the default
  assert sections.from_section(Outer, {"name": "b", "ranges": [1, 2]}) == Outer("b", (1, 2))


def test_unknown_keys_are_named_at_every_depth():
  with pytest.raises(ValueError, match=r"unknown config key config.bogus; known: \['inner'"):
    sections.from_section(Outer, {"name": "a", "bogus": 1})
  with pytest.raises(
      ValueError, match=r"unknown config key config.inner.sise; known: \['scale', 'size'\]"
  ):
    sections.from_section(Outer, {"name": "a", "inner": {"sise": 1}})


def test_parsers_renames_and_fixed_keys():
  parse = {"weight": sections.comma_list(float, min_items=1)}
  got = sections.from_section(
      Outer,
      {"weight": "1,2.5", "out": "x"},
      "cfg",
      parse,
      ignore=("out",),
      rename={"weight": "weights"},
      name="fixed",
  )
  assert got == Outer("fixed", weights=(1.0, 2.5))
  with pytest.raises(ValueError, match=r"cfg.weight='1,x': must be a comma list of float values"):
    sections.from_section(
        Outer, {"weight": "1,x"}, "cfg", parse, rename={"weight": "weights"}, name="n"
    )
  with pytest.raises(
      ValueError, match=r"cfg.weight='': must be a comma list of float values, at least 1"
  ):
    sections.from_section(
        Outer, {"weight": ""}, "cfg", parse, rename={"weight": "weights"}, name="n"
    )
  # the section's name for a renamed field: the field's own name is not a key
  with pytest.raises(ValueError, match="unknown config key cfg.weights"):
    sections.from_section(
        Outer, {"weights": "1"}, "cfg", parse, rename={"weight": "weights"}, name="n"
    )
  assert sections.comma_list(str)(" a, ,b") == ("a", "b") and sections.comma_list(int)([1, 2]) == (
      1,
      2,
  )


def test_the_main_jobs_collection_sections_read_back_to_the_defaults():
  """The main job's sections are CollectConfig's defaults (but its chunk size) and read back
  to the same dataclass; an unknown key of a stage section is named."""
  c = presets.collect_sections()
  want = dataclasses.replace(collect.CollectConfig(), num_envs=16, replans_per_chunk=30)
  assert collect.config_from_dict(c) == want
  c.lidar.unlock()
  c.lidar.bogus = 1
  with pytest.raises(ValueError, match="unknown config key lidar.bogus"):
    collect.config_from_dict(c)
