"""Navigation with another point memory, as a list of steps (``superedge_jax.core.steps``): for
each memory policy a main job whose collection uses it (its classifier learns that memory's
height fields), then naive against SuperEdge with that classifier under the same memory; then
the memories side by side. Each step is a folder under ``config.root``, skipped when done and
refused when its settings changed; the main jobs and the navigation resume where they stopped.
"""

from __future__ import annotations

from pathlib import Path

import ml_collections

from superedge_jax.core import steps
from superedge_jax.core.files import write_json
from superedge_jax.navigation import study as navigation_study
from superedge_jax.pipeline import presets, study
from superedge_jax.sim.locomotion import policy_by_name

# the navigation keys each memory's navigation sets itself
NAV_SET = ("classifier", "config_from", "resume_dir", "out", "policy")


def get_config(preset: str = "cpu_demo") -> ml_collections.ConfigDict:
  """``memories`` (memory.policy values, comma-separated), ``model`` (the main job's model
  navigated with), ``root``, ``pipeline`` (the preset's main job) and ``nav`` (navigate's keys)."""
  c = ml_collections.ConfigDict(
      {"memories": "ring,voxel", "model": "cnn", "root": "runs/memory_nav"}
  )
  c.pipeline = presets.get_config(preset)
  c.pipeline.video.enabled = False
  c.nav = navigation_study.section(drop=NAV_SET)
  return c


def step_list(c) -> list:
  """The study's steps: ``main_<memory>`` and ``nav_<memory>`` per memory, then ``compare``."""
  out = []
  for m in [x for x in str(c.memories).split(",") if x]:
    pc = ml_collections.ConfigDict(c.pipeline.to_dict())
    pc.memory.policy = m
    out.append(
        steps.Step(f"main_{m}", lambda f, _, pc=pc: main_job(pc, f), pc.to_dict(), resumes=True)
    )
    out.append(
        steps.Step(
            f"nav_{m}",
            lambda f, i, m=m: navigate(c, i[f"main_{m}"], f),
            {"nav": c.nav.to_dict(), "model": c.model},
            (f"main_{m}",),
            resumes=True,
        )
    )
  navs = tuple(s.name for s in out if s.name.startswith("nav_"))
  out.append(steps.Step("compare", lambda f, i: compare(i, f), None, navs, on_change="rerun"))
  return out


def main_job(pc, folder: Path):
  pc.run_dir = str(folder)
  study.validate(pc)
  study.run_study(pc)


def navigate(c, run: Path, folder: Path) -> dict:
  cfg = navigation_study.config_from_dict(
      c.nav,
      "config.nav",
      classifier=str(run / "studies" / "all" / "checkpoints" / c.model),
      config_from=str(run),
      resume_dir=str(folder / "resume"),
      policy=str(c.pipeline.policy),
  )
  res = navigation_study.NavigationRun(cfg, policy_by_name(cfg.policy)).run()
  write_json(folder / "navigation.json", res)
  return {
      k: {r: v[r] for r in ("success_rate", "fall_rate", "timeout_or_running_rate")}
      for k, v in res.items()
  }


def compare(navs: dict, folder: Path) -> dict:
  rows = {name[4:]: steps.read_step(d)["result"] for name, d in navs.items()}
  write_json(folder / "compare.json", rows)
  return rows


def run(c, log=print) -> dict:
  """Every step run, resumed or skipped (``{step: result}``)."""
  study.validate(c.pipeline)
  return steps.run_steps(step_list(c), c.root, log=log)
