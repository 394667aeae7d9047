"""The collection's config: :class:`CollectConfig` (sizes, periods, end rules and the stage
configs it holds) and its config sections (``experiments/configs/collect.py``, the main job's).

In: a nested dict / ConfigDict with sections ``collect``, ``lidar``, ``cameras``, ``memory``,
``edges``, ``graph``, ``tracker``, ``fall``. Out: a :class:`CollectConfig` (``config_from_dict``)
and back (``to_sections``).
"""

from __future__ import annotations

import dataclasses

import ml_collections
import numpy as np

from superedge_jax.core import sections
from superedge_jax.perception import cameras as perception_cameras
from superedge_jax.perception import edges as perception_edges
from superedge_jax.perception import lidar as perception_lidar
from superedge_jax.perception import memory as perception_memory
from superedge_jax.planning import graph as planning_graph
from superedge_jax.planning import tracker as planning_tracker
from superedge_jax.sim.locomotion import fall as locomotion_fall

SENSORS = ("lidar", "cameras", "both")


@dataclasses.dataclass(frozen=True)
class CollectConfig:
  """Settings of the collection loop (sizes, periods, end rules) and of its stages."""

  num_envs: int = 2  # robots walking at once (on an accelerator: divisible by the devices)
  terrain: str = "train"  # terrain distribution (terrains/<name>.json)
  replans_per_chunk: int = 40  # replan periods per chunk (one jitted call)
  control_per_replan: int = 50  # control steps (50 Hz) between replans: 1 s
  lidar_every: int = 25  # control steps between lidar scans: 0.5 s
  sample_every: int = 5  # control steps between samples: 0.1 s
  lookahead_edges: int = 4  # K: edges of each plan turned into examples
  # at most the chunk's length (checked): a longer rollout could never end in one
  rollout_timeout_s: float = 30.0
  stuck_window_s: float = 6.0  # stuck: moved less than stuck_progress in this long
  # metres of progress toward the goal that a rollout must make in stuck_window_s
  stuck_progress: float = 0.3
  max_path_len: int = 64  # nodes a plan may hold
  # > 0: every replan, only the envs whose rollout ended draw their next terrain, start and
  # goal, in blocks of ceil(reset_fraction * num_envs) envs (a loop of as many blocks as
  # needed); 0: every env draws every replan and keeps the draw where its rollout ended.
  # Same data either way (tested); the blocks add compile time and paid nothing on CPU.
  reset_fraction: float = 0.0
  # 0: every env replans at once (vmap); b > 0: in batches of b envs (lax.map), each batch's
  # LazySP rounds ending with its own slowest env (1: each env on its own): faster on a CPU
  # with the SuperEdge planner, the same plans (planning.risk.plan_envs)
  plan_batch: int = 0
  # what scans into the point memory: "lidar", "cameras" or "both" (the ANYmal C's lidar and
  # its four depth cameras: higher validation AUC than the lidar alone for every model and
  # seed, docs/results.md)
  sensors: str = "both"
  lidar: perception_lidar.LidarConfig = perception_lidar.LidarConfig(
      azimuth_steps=180, max_range=10.0
  )
  cameras: perception_cameras.CameraConfig = perception_cameras.CameraConfig()
  memory: perception_memory.MemoryConfig = perception_memory.MemoryConfig(capacity=16384)
  edges: perception_edges.EdgeConfig = perception_edges.EdgeConfig()
  graph: planning_graph.GraphConfig = planning_graph.GraphConfig(num_nodes=400)
  tracker: planning_tracker.TrackerConfig = planning_tracker.TrackerConfig(
      max_speed=0.8, max_yaw_rate=1.0
  )
  fall: locomotion_fall.FallConfig = locomotion_fall.FallConfig()
  trace: bool = False  # also record the full qpos at every sample (for videos)
  # a plan that is not found (SuperEdge's refuse_blocked: every route crosses a blocked edge)
  # ends the rollout as "no_route" at once; False: the robot stands until the stuck rule ends it
  end_without_route: bool = False
  # also bin the left route's next edge at every replan (EdgeRecord.left_points, the turn-back
  # causes of navigation.records); navigation sets it, a collection need not pay for it
  route_records: bool = False

  def validate(self, terrain_cell=None):
    for name in (
        "num_envs",
        "replans_per_chunk",
        "control_per_replan",
        "lidar_every",
        "sample_every",
        "lookahead_edges",
        "max_path_len",
    ):
      v = getattr(self, name)
      if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
        raise ValueError(f"collect.{name} must be an integer >= 1, got {v!r}")
    if self.control_per_replan % self.lidar_every:
      raise ValueError(
          f"collect.control_per_replan={self.control_per_replan} must be a multiple of "
          f"collect.lidar_every={self.lidar_every}"
      )
    if self.lidar_every % self.sample_every:
      raise ValueError(
          f"collect.lidar_every={self.lidar_every} must be a multiple of "
          f"collect.sample_every={self.sample_every}"
      )
    if self.lookahead_edges > self.max_path_len - 1:
      raise ValueError(f"collect.lookahead_edges={self.lookahead_edges} exceeds max_path_len - 1")
    if not isinstance(self.plan_batch, (int, np.integer)) or not 0 <= self.plan_batch:
      raise ValueError(
          f"collect.plan_batch must be an integer >= 0 (0: every env at once), got {self.plan_batch!r}"
      )
    if not 0.0 <= self.reset_fraction <= 1.0:
      raise ValueError(f"collect.reset_fraction must be in [0, 1], got {self.reset_fraction!r}")
    for name in ("rollout_timeout_s", "stuck_window_s", "stuck_progress"):
      if not getattr(self, name) > 0:
        raise ValueError(f"collect.{name} must be > 0, got {getattr(self, name)}")
    if self.sensors not in SENSORS:
      raise ValueError(f"collect.sensors must be one of {SENSORS}, got {self.sensors!r}")
    self.lidar.validate()
    self.cameras.validate()
    if (self.control_per_replan // self.lidar_every) % self.cameras.every:
      raise ValueError(
          f"cameras.every={self.cameras.every} must divide the scans per replan "
          f"(collect.control_per_replan / collect.lidar_every = "
          f"{self.control_per_replan // self.lidar_every})"
      )
    self.memory.validate()
    self.edges.validate(terrain_cell)
    self.graph.validate()
    self.fall.validate()
    return self


# the stage configs a CollectConfig holds, by section name (the config files' sections)
SECTIONS = {
    "lidar": perception_lidar.LidarConfig,
    "cameras": perception_cameras.CameraConfig,
    "memory": perception_memory.MemoryConfig,
    "edges": perception_edges.EdgeConfig,
    "graph": planning_graph.GraphConfig,
    "tracker": planning_tracker.TrackerConfig,
    "fall": locomotion_fall.FallConfig,
}


# the collection settings an edge's classifier input is built from (its sensors, memory and
# patch): a classifier is used only on inputs made under the same ones
INPUT_SECTIONS = ("lidar", "cameras", "memory", "edges")
INPUT_COLLECT_KEYS = ("sensors", "lidar_every", "control_per_replan")


def input_differences(given: CollectConfig, own: CollectConfig) -> list:
  """``[(key, given's value, own's value)]`` of every input setting (:data:`INPUT_SECTIONS`,
  :data:`INPUT_COLLECT_KEYS`) in which two collection configs differ, keys dotted."""
  pairs = [(f"collect.{k}", getattr(given, k), getattr(own, k)) for k in INPUT_COLLECT_KEYS]
  for sec in INPUT_SECTIONS:
    a, b = dataclasses.asdict(getattr(given, sec)), dataclasses.asdict(getattr(own, sec))
    pairs += [(f"{sec}.{k}", a[k], b[k]) for k in a]
  return [p for p in pairs if p[1] != p[2]]


def config_from_dict(c) -> CollectConfig:
  """A :class:`CollectConfig` from a nested dict / ConfigDict with sections ``collect``,
  ``lidar``, ``cameras``, ``memory``, ``edges``, ``graph``, ``tracker``, ``fall`` (see
  ``experiments/configs/collect.py``); unknown keys raise, naming the key."""
  kw = {
      name: sections.from_section(cls, c[name], name) for name, cls in SECTIONS.items() if name in c
  }
  return sections.from_section(CollectConfig, c["collect"], "collect", **kw)


def to_sections(cfg: CollectConfig = CollectConfig(), **collect) -> ml_collections.ConfigDict:
  """The config sections of ``cfg`` (the ``collect`` section: its own fields, with the
  ``collect`` keys given here changed; one section per stage config)."""
  c = ml_collections.ConfigDict()
  c.collect = sections.to_section(cfg, exclude=SECTIONS, **collect)
  for name in SECTIONS:
    c[name] = sections.to_section(getattr(cfg, name))
  return c
