"""What a trained classifier predicts over each kind of tile of a tiled distribution
(``nav_test``), with every field fully observed: the upper bound of what the navigation can
avoid. Each graph edge is binned from the field's grid vertices (every vertex a point), its
reference height the ground under its first node plus the standing base height, at zero
distance from the robot; an edge belongs to a tile kind when it crosses that kind's tiles
and only flat ones besides. With ``observe_from`` distances, each kind's edges are also
judged as the lidar of a robot walking at them from that far sees them
(:func:`approach_observation`), with the share whose observed heights show a rise or drop,
against the share whose ground has one.
"""

from __future__ import annotations

import dataclasses
import json

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
from ml_collections import config_dict

from superedge_jax.classifier import checkpoints as classifier_checkpoints

from superedge_jax.core import sections
from superedge_jax.navigation import edge_model
from superedge_jax.navigation.study import run_collect_config
from superedge_jax.perception import edges
from superedge_jax.perception import lidar
from superedge_jax.planning import graph as planning_graph
from superedge_jax.planning import risk
from superedge_jax.sim import terrain as sim_terrain
from superedge_jax.sim.scene.anymal_c import STANDING_HEIGHT

THRESHOLDS = (0.05, 0.1, 0.2, 0.5)
SPREAD = 0.15  # m: a rise or drop along an edge that counts as a hazard seen or there


def edge_probabilities(model, graph, heights, size, cell, edge_cfg, batch=64):
  """p of every graph edge on one fully observed field (rows, cols)."""
  x, y = sim_terrain.grid_xy(heights.shape, size, cell)
  pts = jnp.stack([x.ravel(), y.ravel(), heights.ravel()], 1)
  valid = jnp.ones(pts.shape[0], bool)
  a, b = graph.nodes[graph.edges[:, 0]], graph.nodes[graph.edges[:, 1]]

  def one(ab):
    aa, bb = ab
    ground = sim_terrain.height_at(sim_terrain.HeightField(heights, size, cell), aa[0], aa[1])
    f = edges.edge_heightfield(pts, valid, aa, bb, ground + STANDING_HEIGHT, edge_cfg)
    return f.heights, f.counts

  h, c = jax.lax.map(one, (a, b), batch_size=batch)
  return model.predict(h, c, jnp.zeros(h.shape[0]))


def kind_edges(on, kind):
  """(F, E) mask of the edges of a tile kind, from ``on`` (F, samples, E), the family name under
  each sample of each edge: for "flat", edges on flat tiles only; for a hazard, edges that
  cross its tiles and only flat ones besides."""
  if kind == "flat":
    return (on == "flat").all(1)
  return (on == kind).any(1) & np.isin(on, ["flat", kind]).all(1)


def approach_observation(
    heights, size, cell, a, b, distance, lidar_cfg, edge_cfg, scans=4, step=0.5
):
  """One edge as a robot walking straight at it sees it: the points of ``scans`` lidar
  revolutions taken from ``distance``, ``distance + step``, ... metres before its first node
  ``a`` on the line through ``b`` (base at the standing height over the ground there, heading
  along the edge), binned with the last pose's base height as reference: the edge field of a
  memory that holds only these scans."""
  hf = sim_terrain.HeightField(heights, size, cell)
  u = (b - a) / jnp.maximum(jnp.linalg.norm(b - a), 1e-6)
  yaw = jnp.arctan2(u[1], u[0])
  quat = jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)])
  back = distance + step * jnp.arange(scans, dtype=jnp.float32)[::-1]  # farthest first

  def one(d):
    xy = a - d * u
    pos = jnp.array([xy[0], xy[1], sim_terrain.height_at(hf, xy[0], xy[1]) + STANDING_HEIGHT])
    sc = lidar.scan(jax.random.key(0), hf, pos, quat, lidar_cfg)
    return sc.points, sc.valid, pos[2]

  pts, ok, z = jax.vmap(one)(back)
  return edges.edge_heightfield(pts.reshape(-1, 3), ok.reshape(-1), a, b, z[-1], edge_cfg)


def corridor_spread(field, a, b, edge_cfg, width=0.3):
  """Max minus min of the observed cell heights of an edge field whose cell centres lie within
  ``width`` of the edge segment (0 when fewer than two such cells hold points)."""
  g, r = int(edge_cfg.grid), edge_cfg.half_side
  cc = (jnp.arange(g) + 0.5) / g * 2 * r - r
  cx, cy = jnp.meshgrid(cc, cc)  # [row = region y, col = region x]
  ends = edges.region_coords(jnp.stack([a, b]), a, b, edge_cfg)
  near = (
      edges.segment_distance(jnp.stack([cx.ravel(), cy.ravel()], 1), ends[0], ends[1]).reshape(g, g)
      < width
  )
  seen = near & (field.counts > 0)
  hi = jnp.max(jnp.where(seen, field.heights, -jnp.inf))
  lo = jnp.min(jnp.where(seen, field.heights, jnp.inf))
  return jnp.where(jnp.sum(seen) >= 2, hi - lo, 0.0)


def ground_spread(heights, size, cell, a, b, samples=41):
  """Max minus min of the terrain height along the segment a-b (the ground truth)."""
  hf = sim_terrain.HeightField(heights, size, cell)
  xy = a[None] + jnp.linspace(0.0, 1.0, samples)[:, None] * (b - a)[None]
  z = jax.vmap(lambda q: sim_terrain.height_at(hf, q[0], q[1]))(xy)
  return jnp.max(z) - jnp.min(z)


def edge_tiles(graph, size, tiles, samples=21):
  """(samples, E) tile (row, column) indices along every edge."""
  a = np.asarray(graph.nodes)[np.asarray(graph.edges)[:, 0]]
  b = np.asarray(graph.nodes)[np.asarray(graph.edges)[:, 1]]
  s = np.linspace(0.0, 1.0, samples)[:, None, None]
  tr, tc = sim_terrain.tile_of(a[None] + s * (b - a)[None], size, tiles)
  return np.asarray(tr), np.asarray(tc)


@dataclasses.dataclass(frozen=True)
class HazardConfig:
  """One hazard table: the classifier, the tiled distribution and how its edges are seen."""

  classifier: str
  terrain: str = "nav_test"  # a distribution of one tiled mixture component
  fields: int = 16
  seed: int = 7
  # the classifier's run folder or config.json: its graph and edge settings
  config_from: str | None = None
  observe_from: tuple = ()  # distances (m) to judge each kind's edges from, as the lidar sees them
  scans: int = 4  # revolutions, 0.5 m apart
  edges_per_kind: int = 200
  lidar_pitch_deg: float | None = None

  def validate(self):
    if any(not d >= 0 for d in self.observe_from) or self.scans < 1 or self.edges_per_kind < 1:
      raise ValueError(
          f"config.observe_from distances must be >= 0, scans and edges_per_kind >= 1; got "
          f"{self.observe_from}, {self.scans}, {self.edges_per_kind}"
      )
    if self.fields < 1:
      raise ValueError(f"fields={self.fields} must be >= 1")
    return self


def get_config() -> ml_collections.ConfigDict:
  """The config of ``experiments/hazard_risk.py`` (``experiments/configs/hazard_risk.py``):
  :class:`HazardConfig`'s fields at their defaults (the one source), ``observe_from`` a comma
  list of distances, the optional ones unset, and ``out``: a results JSON ("" none)."""
  d = HazardConfig(classifier="")
  c = sections.to_dict(d)
  c.update(observe_from="", config_from="", out="", lidar_pitch_deg=config_dict.placeholder(float))
  return ml_collections.ConfigDict(c)


def config_from_dict(c) -> HazardConfig:
  """The :class:`HazardConfig` of a :func:`get_config`-shaped config (``out`` aside), checked;
  one ValueError naming the key."""
  if not c.get("classifier"):
    raise ValueError("config.classifier: a classifier checkpoint folder (bce) is required")
  parse = {"observe_from": sections.comma_list(float), "config_from": lambda v: v or None}
  return sections.from_section(HazardConfig, c, "config", parse, ignore=("out",)).validate()


def run_and_write(c, log=print) -> dict:
  """The hazard table of a :func:`get_config` config, written to ``c.out`` where set."""
  res = hazard_table(config_from_dict(c), log=log)
  if c.out:
    from superedge_jax.core.files import write_json

    write_json(c.out, {"config": c.to_dict(), **res})
  return res


def hazard_table(a: HazardConfig, log=print) -> dict:
  """{"rows": per tile kind the edges' p quantiles, fully observed; "observed_from": per kind
  and distance, as the lidar sees them (empty without ``observe_from``)}."""
  a = a.validate()
  dist = sim_terrain.load_distribution(a.terrain)
  p = sim_terrain.tiled_mixture(dist)
  if p is None:
    raise ValueError(
        f"terrain={a.terrain!r} must have one component of family 'mixture', "
        f"got {[c.family for c in dist.components]}"
    )
  names = list(p["families"])
  predict, _, _ = classifier_checkpoints.load_classifier(a.classifier)
  model = edge_model.classifier_edge_model(predict)
  cfg = run_collect_config(a.config_from)
  if a.lidar_pitch_deg is not None:
    try:
      cfg = dataclasses.replace(
          cfg, lidar=dataclasses.replace(cfg.lidar, pitch_deg=a.lidar_pitch_deg).validate()
      )
    except ValueError as e:
      raise ValueError(f"lidar_pitch_deg={a.lidar_pitch_deg}: {e}") from None
  graph = planning_graph.build_graph(tuple(dist.size), cfg.graph)
  keys = jax.random.split(jax.random.key(a.seed), a.fields)
  fields = jax.jit(jax.vmap(lambda k: sim_terrain.sample_terrain(k, dist).heightfield.data))(keys)
  tiles = np.asarray(jax.vmap(lambda k: sim_terrain.sample_tiles(k, dist))(keys))  # (F, t, t)
  tr, tc = edge_tiles(graph, dist.size, tiles.shape[1])
  prob = jax.jit(lambda h: edge_probabilities(model, graph, h, dist.size, dist.cell, cfg.edges))
  probs = np.stack([np.asarray(prob(h)) for h in fields])  # (F, E)
  kinds = [n for n in dict.fromkeys(names) if n != "flat"]
  on = np.asarray(names)[
      tiles[:, tr, tc]
  ]  # (F, samples, E) family name under each sample of each edge
  rows = {}
  for kind in ["flat"] + kinds:
    pk = probs[kind_edges(on, kind)]
    rows[kind] = {
        "edges": int(pk.size),
        "median_p": float(np.median(pk)) if pk.size else None,
        **{f"p>{t:g}": float((pk > t).mean()) if pk.size else None for t in THRESHOLDS},
    }
    log(f"{kind} {json.dumps(rows[kind])}")
  observed = (
      observed_rows(a, model, graph, fields, dist, cfg, on, kinds, log) if a.observe_from else {}
  )
  return {"rows": rows, "observed_from": observed}


def observed_rows(a, model, graph, fields, dist, cfg, on, kinds, log=print):
  """Per tile kind: the share of the drawn edges whose ground rises or falls by more than
  SPREAD along them, then per distance the share the planner counts as observed (>=
  NavConfig.min_points points), whose observed heights spread by more than SPREAD near the
  edge (``corridor_spread``), and observed with p above each threshold."""
  min_points = risk.NavConfig().min_points
  rng = np.random.default_rng(a.seed)
  a_xy, b_xy = graph.nodes[graph.edges[:, 0]], graph.nodes[graph.edges[:, 1]]

  @jax.jit
  def judge(fi, ei, d):
    def one(args):
      f_, e_ = args
      fld = approach_observation(
          fields[f_],
          tuple(dist.size),
          dist.cell,
          a_xy[e_],
          b_xy[e_],
          d,
          cfg.lidar,
          cfg.edges,
          a.scans,
      )
      return (
          fld.heights,
          fld.counts,
          fld.n_points,
          corridor_spread(fld, a_xy[e_], b_xy[e_], cfg.edges),
      )

    h, c, n, sp = jax.lax.map(one, (fi, ei), batch_size=32)
    return model.predict(h, c, jnp.zeros(h.shape[0])), n, sp

  truth = jax.jit(
      jax.vmap(
          lambda f_, e_: ground_spread(fields[f_], tuple(dist.size), dist.cell, a_xy[e_], b_xy[e_])
      )
  )

  out = {}
  for kind in ["flat"] + kinds:
    sel = kind_edges(on, kind)
    fi, ei = np.nonzero(sel)
    if fi.size == 0:
      continue
    pick = rng.choice(fi.size, size=min(a.edges_per_kind, fi.size), replace=False)
    fi, ei = jnp.asarray(fi[pick], jnp.int32), jnp.asarray(ei[pick], jnp.int32)
    out[kind] = {f"ground_spread>{SPREAD:g}": float((np.asarray(truth(fi, ei)) > SPREAD).mean())}
    log(f"{kind} {json.dumps(out[kind])}")
    for d in a.observe_from:
      p, n, sp = (np.asarray(x) for x in judge(fi, ei, jnp.float32(d)))
      seen = n >= min_points
      row = {
          "edges": int(p.size),
          "observed": float(seen.mean()),
          "median_points": float(np.median(n)),
          f"observed_spread>{SPREAD:g}": float((seen & (sp > SPREAD)).mean()),
          **{f"observed_and_p>{t:g}": float((seen & (p > t)).mean()) for t in THRESHOLDS},
      }
      out[kind][f"{d:g}"] = row
      log(f"{kind} from {d:g} m {json.dumps(row)}")
  return out
