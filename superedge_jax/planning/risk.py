"""SuperEdge as a lazy edge evaluator inside the planner.

At each replan the robot plans with LazySP (:func:`superedge_jax.planning.planner.lazy_plan`) on
optimistic edge costs (the edge lengths); each round, the unevaluated edges of the current
best path become edge height fields from the robot's current point memory and go through
the trained classifier in one batch (at most ``eval_batch`` of them, in path order). An
evaluated edge costs

  length * (1 + risk_weight * p)       if p <= block_threshold,
  length * (1 + risk_weight) + block_cost   otherwise (blocked, kept finite so that a goal
                                              behind only risky edges is still reachable),

with p the predicted fall probability. A regression model (``cost_scale`` > 0) predicts a
cost c instead (a failure cost, the energy per metre or the speed-tracking error, see
``dataset.TARGETS``); p is then its excess over the typical edge, p = max(c - cost_offset, 0)
/ cost_scale, so that the same weights and block rule apply (the threshold may exceed 1).
Unobserved edges (fewer than ``min_points`` points in
their region) cost as if their p were ``unobserved_p`` (default 0: their optimistic cost, the
length): the robot does not avoid what it has not seen, and judges the edge again at the next
replan once it has. With a large risk weight, p = 0 makes every unseen edge far cheaper than
any seen one, so that the planner keeps choosing routes over ground it has not seen yet and
turns away from each once it is seen; a prior such as the training data's failure rate puts
unseen and seen edges on one scale. Since every evaluated cost is at
least the edge length, LazySP's result is the best path under these costs, whichever edges
it judged on the way (once it converges inside ``max_rounds``).

Two settings change the work and not the result: ``binning="once"`` makes every edge's
field in one pass over the memory per replan (:mod:`superedge_jax.planning.edge_bins`), so
that a round only gathers its edges' fields and runs the classifier on them (``"per_edge"``
bins the whole memory again for each judged edge); ``prefetch`` judges the edges nearest
the robot in one batch before the first plan, so that fewer rounds remain (a ``prefetch`` of
at least the graph's edge count judges every edge once, in one batch, and leaves one A*);
``settle_unobserved`` (with ``binning="once"``, which counts every edge's points before the
first plan) takes the unobserved edges as judged at their known cost, so that no round spends
its batch on them.

``hysteresis`` h > 0 keeps the route: every edge of the last plan costs (1 - h) times its
cost above, so that another route is taken only where it is cheaper by more than a fraction h
of the part of the last plan it leaves. (With the risk cost alone, routes whose costs cross
as the memory fills make the robot turn back and forth.) A* then runs with the heuristic
weight 1 - h, which keeps it admissible, and the optimistic costs are scaled alike, so that
LazySP's result stays the best path under the scaled costs.

``commit_after`` n > 0 detects an oscillating route: once a rollout's route has turned back n
times (the rollout env's count, see ``rollout.env.turned_back``), the last plan's edges ahead
cost (1 - ``commit_hysteresis``) times theirs instead, so that the robot keeps its route unless an
edge on it is blocked or another route is cheaper by most of the rest of it.

``search="sweep"`` runs each LazySP round's shortest path as the dense sweep of
:func:`superedge_jax.planning.planner.sweep_plan` instead of A* (the same plans, far fewer
sequential steps on an accelerator). The fast planner is ``search="sweep"``,
``settle_unobserved`` and a ``prefetch`` of about the edges a robot observes at once: every
observed edge near the robot judged in one batch, then one sweep, and a further round only
where the path still crosses an observed edge beyond the prefetch.

``judgement`` keeps what the classifier said of an edge across replans, in the planner's
``belief`` (E,) (the rollout env's state; NaN: never judged). ``"none"``: each replan judges
from the current memory alone, so that an edge whose points leave a bounded point memory goes
back to the unobserved cost. ``"last"``: an edge that now holds fewer than ``min_points``
points keeps the p it was last judged at (a re-observed edge is judged afresh). ``"max"``: an
edge costs the largest p it was ever judged at. The belief is updated from the prefetch batch
(the edges nearest the robot), so these need ``prefetch`` > 0 and ``settle_unobserved``; with
those two and ``"none"``, the belief holds this replan's judgements alone (for the records).

``fields="terrain"`` judges every edge on the terrain's own heights instead of the point
memory (every cell known, counts 1: the input of a classifier trained with
``train.heights="true"``), the privileged planner beside SuperEdge; with
:func:`hazard_edge_model` as the model it is the hazard-map oracle: an edge is blocked where
the terrain under it rises or drops by more than a relief, known everywhere from the start.

``judge_distance`` >= 0 gives the classifier this robot-to-edge distance for every edge instead of
its own. A classifier trained on plan-time labels learns that near edges fail more often (a far
edge's corridor is walked later, often after the rollout ended), so that the edge the robot
heads for looks riskier than the same ground on another route further away; when the robot
turns to that route, its edges become the near ones, and the routes' costs cross back.

``give_up_after`` n > 0: once a rollout's route has turned back n times the planner says there is
no acceptable route (the plan is not found; the rollout env ends the rollout as "no route"): a
robot that keeps turning between routes into ground it judges too risky stops and says so
instead of walking until the rollout's time is up.

``refuse_blocked``: where the best route crosses a blocked edge (every route does), the plan
is not found: the rollout env ends such a rollout as "no route" instead of walking it.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from superedge_jax.perception import edges
from superedge_jax.planning import edge_bins
from superedge_jax.planning import planner
from superedge_jax.planning.graph import Graph

BINNINGS = ("once", "per_edge")
JUDGEMENTS = ("none", "last", "max")
FIELDS = ("memory", "terrain")


@dataclasses.dataclass(frozen=True)
class NavConfig:
  """How SuperEdge turns a classifier's output into edge costs, and LazySP's limits."""

  risk_weight: float = 4.0
  block_threshold: float = 0.5
  block_cost: float = 1000.0
  min_points: int = 10
  max_rounds: int = 32
  eval_batch: int = 16  # edges judged per LazySP round (the path's first unevaluated ones)
  cost_scale: float = 0.0  # 0: the model gives probabilities; > 0: a regression's cost, see above
  cost_offset: float = 0.0
  binning: str = "once"  # "once": every edge's field in one pass per replan (edge_bins); "per_edge"
  prefetch: int = 0  # > 0: the first round also judges this many edges nearest the robot
  hysteresis: float = 0.0  # in [0, 1): the last plan's edges cost (1 - hysteresis) times theirs
  commit_after: int = 0  # > 0: after this many turn-backs the hysteresis is commit_hysteresis
  commit_hysteresis: float = 0.8
  unobserved_p: float = 0.0  # the p an unobserved edge is costed at (0: its length)
  # binning "once": edges under min_points count as judged (known cost)
  settle_unobserved: bool = False
  search: str = "astar"  # each round's shortest path: "astar" or "sweep" (planner.SEARCHES)
  judgement: str = "none"  # what is kept of an edge's p across replans: JUDGEMENTS, see above
  refuse_blocked: bool = False  # no plan where the best route crosses a blocked edge
  give_up_after: int = 0  # > 0: no plan once the rollout has turned back this many times
  fields: str = "memory"  # what the edges are judged on: FIELDS ("terrain": privileged)
  # < 0: the classifier reads each edge's own distance from the robot; >= 0: every edge's p as
  # at this distance, so that nearer edges do not look riskier for being near (see module doc)
  judge_distance: float = -1.0

  def validate(self):
    top = "" if self.cost_scale > 0 else ", <= 1 for a probability model"
    if (
        self.risk_weight < 0
        or not self.block_threshold > 0
        or self.block_cost < 0
        or (self.cost_scale == 0 and self.block_threshold > 1)
    ):
      raise ValueError(
          f"navigate: risk_weight >= 0, block_threshold > 0{top}, block_cost >= 0 required; got "
          f"{self.risk_weight}, {self.block_threshold}, {self.block_cost}"
      )
    if not self.cost_scale >= 0:
      raise ValueError(
          f"navigate: cost_scale >= 0 required (0: probabilities), got {self.cost_scale}"
      )
    if int(self.eval_batch) < 1:
      raise ValueError(f"navigate: eval_batch >= 1 required; got {self.eval_batch}")
    if self.binning not in BINNINGS:
      raise ValueError(f"navigate: binning must be one of {BINNINGS}; got {self.binning!r}")
    if int(self.prefetch) < 0:
      raise ValueError(f"navigate: prefetch >= 0 required; got {self.prefetch}")
    if not 0.0 <= self.unobserved_p <= self.block_threshold:
      raise ValueError(
          f"navigate: unobserved_p must be in [0, block_threshold = {self.block_threshold}]; got "
          f"{self.unobserved_p}"
      )
    if not 0.0 <= self.hysteresis < 1.0:
      raise ValueError(f"navigate: hysteresis must be in [0, 1); got {self.hysteresis}")
    if int(self.commit_after) < 0 or not self.hysteresis <= self.commit_hysteresis < 1.0:
      raise ValueError(
          f"navigate: commit_after >= 0 (0: off) and commit_hysteresis in [hysteresis = "
          f"{self.hysteresis}, 1) required; got {self.commit_after}, {self.commit_hysteresis}"
      )
    if self.settle_unobserved and self.binning != "once":
      raise ValueError(
          f"navigate: settle_unobserved needs binning='once' (the edges' point counts before the "
          f"first plan); got binning={self.binning!r}"
      )
    if self.search not in planner.SEARCHES:
      raise ValueError(f"navigate: search must be one of {planner.SEARCHES}; got {self.search!r}")
    if self.judgement not in JUDGEMENTS:
      raise ValueError(f"navigate: judgement must be one of {JUDGEMENTS}; got {self.judgement!r}")
    if self.judgement != "none" and not (self.settle_unobserved and int(self.prefetch) > 0):
      raise ValueError(
          f"navigate: judgement={self.judgement!r} needs settle_unobserved=True and prefetch > 0 "
          f"(the belief is updated from the prefetch batch); got settle_unobserved="
          f"{self.settle_unobserved}, prefetch={self.prefetch}"
      )
    if self.fields not in FIELDS:
      raise ValueError(f"navigate: fields must be one of {FIELDS}; got {self.fields!r}")
    if self.fields == "terrain" and self.binning != "once":
      raise ValueError(
          f"navigate: fields='terrain' needs binning='once' (every edge's field at once); got "
          f"binning={self.binning!r}"
      )
    if int(self.give_up_after) < 0:
      raise ValueError(
          f"navigate: give_up_after >= 0 required (0: never); got {self.give_up_after}"
      )
    if self.refuse_blocked and not self.block_cost > 0:
      raise ValueError(
          f"navigate: refuse_blocked needs block_cost > 0 (it tells a blocked edge by its cost); "
          f"got block_cost={self.block_cost}"
      )
    if int(self.min_points) < 0 or int(self.max_rounds) < 1:
      raise ValueError(
          f"navigate: min_points >= 0 and max_rounds >= 1 required; got {self.min_points}, "
          f"{self.max_rounds}"
      )
    return self


class EdgeModel(NamedTuple):
  """``apply(params, heights (N, G, G), counts (N, G, G), distance (N,)) -> p_fall (N,)``,
  jittable, and its ``params`` (a pytree: a classifier's weights and calibration). The planner
  passes ``params`` as data, so that a compiled program serves every model of the same
  ``apply`` and parameter shapes."""

  apply: Callable
  params: Any = ()

  def predict(self, heights, counts, distance):
    return self.apply(self.params, heights, counts, distance)


def fixed_edge_model(predict: Callable) -> EdgeModel:
  """A rule without parameters, ``predict(heights, counts, distance) -> p``, as an EdgeModel."""
  return EdgeModel(lambda _, h, c, d: predict(h, c, d))


@functools.lru_cache(maxsize=8)
def hazard_edge_model(relief: float = 0.15) -> EdgeModel:
  """The oracle's rule on the terrain's own heights: p = 1 where the ground over the edge's
  region rises or drops by more than ``relief`` metres (highest minus lowest cell), else 0."""
  if not relief > 0:
    raise ValueError(f"hazard_edge_model: relief must be > 0 m, got {relief}")
  return fixed_edge_model(
      lambda h, c, d: (jnp.max(h, axis=(1, 2)) - jnp.min(h, axis=(1, 2)) > relief).astype(
          jnp.float32
      )
  )


# edges whose terrain fields are made at once: a sequential map over batches of this many keeps
# the lookups of every edge of every env (1,790 x 512 on a GPU) from being held at once
TERRAIN_BATCH = 128
# edges the classifier judges at once where more are asked (the bounds judge every edge): a
# sequential map over batches of this many keeps every env's activations of 1,790 edges apart
JUDGE_BATCH = 256


def batched_predict(model: EdgeModel, heights, counts, dist) -> jax.Array:
  """``model.predict`` of edges (n, ...), in :data:`JUDGE_BATCH` edges at a time where n is larger."""
  if heights.shape[0] <= JUDGE_BATCH:
    return model.predict(heights, counts, dist)
  return jax.lax.map(
      lambda x: model.predict(x[0][None], x[1][None], x[2][None])[0],
      (heights, counts, dist),
      batch_size=JUDGE_BATCH,
  )


def terrain_fields(hf, a_all, b_all, ref_z, edge_cfg: edges.EdgeConfig) -> edges.EdgeField:
  """Every edge's field on the terrain ``hf`` itself (one sample per cell; counts 1; every edge
  observed): the privileged planner's input, made :data:`TERRAIN_BATCH` edges at a time."""
  h = jax.lax.map(
      lambda ab: edges.true_heightfield(hf, ab[0], ab[1], ref_z, edge_cfg, sub=1),
      (a_all, b_all),
      batch_size=min(TERRAIN_BATCH, int(a_all.shape[0])),
  )
  g = int(edge_cfg.grid)
  return edges.EdgeField(h, jnp.ones_like(h), jnp.full(h.shape[:1], g * g, jnp.int32))


def edge_costs(p, length, observed, cfg: NavConfig):
  if cfg.cost_scale > 0:  # a regression's cost -> its excess over the typical edge
    p = jnp.maximum(p - cfg.cost_offset, 0.0) / cfg.cost_scale
  risky = length * (1.0 + cfg.risk_weight * p)
  blocked = length * (1.0 + cfg.risk_weight) + cfg.block_cost
  unseen = length * (1.0 + cfg.risk_weight * cfg.unobserved_p) if cfg.unobserved_p else length
  return jnp.where(observed, jnp.where(p > cfg.block_threshold, blocked, risky), unseen)


def route_scale(graph: Graph, previous, start, hysteresis: float) -> jax.Array:
  """(E,) cost factors: 1 - ``hysteresis`` on the edges of the last plan ``previous`` (its
  nodes, -1 padded) from node ``start`` on (all of them where it does not pass ``start``), so
  that the edges behind the robot are not favoured; 1 elsewhere."""
  eids = planner.path_edges(graph, previous)
  at = previous[:-1] == start
  ahead = jnp.where(jnp.any(at), jnp.arange(eids.shape[0]) >= jnp.argmax(at), True)
  on = (
      jnp.zeros((graph.num_edges,), bool)
      .at[jnp.where((eids >= 0) & ahead, eids, graph.num_edges)]
      .set(True, mode="drop")
  )
  return jnp.where(on, 1.0 - hysteresis, 1.0).astype(jnp.float32)


def route_hysteresis(cfg: NavConfig, turn_backs=None):
  """The hysteresis of this replan: ``cfg.commit_hysteresis`` once ``turn_backs`` reached
  ``cfg.commit_after`` (> 0), else ``cfg.hysteresis``."""
  if cfg.commit_after <= 0 or turn_backs is None:
    return cfg.hysteresis
  return jnp.where(
      jnp.asarray(turn_backs) >= cfg.commit_after, cfg.commit_hysteresis, cfg.hysteresis
  ).astype(jnp.float32)


def update_belief(belief, p, judged, cfg: NavConfig):
  """The planner's per-edge belief (E,) after judging the edges ``judged`` (E,) bool at ``p``
  (E,): ``cfg.judgement`` "last" (and "none", whose belief starts empty at every replan) keeps
  the newest p, "max" the largest (NaN: never judged)."""
  if cfg.judgement == "max":
    p = jnp.where(jnp.isnan(belief), p, jnp.maximum(belief, p))
  return jnp.where(judged, p, belief).astype(jnp.float32)


def superedge_plan(
    graph: Graph,
    points,
    valid,
    robot_xy,
    ref_z,
    start,
    goal,
    model: EdgeModel,
    edge_cfg: edges.EdgeConfig,
    cfg: NavConfig,
    max_path_len: int = 64,
    bins: edge_bins.EdgeBins = None,
    previous=None,
    belief=None,
    terrain=None,
    turn_backs=None,
) -> planner.LazyResult:
  """One replan of one robot with the classifier as lazy edge evaluator (see module doc).
  ``binning="once"`` reads ``bins`` (:func:`superedge_jax.planning.edge_bins.build_edge_bins`
  of this graph and edge config), built here when not given (the graph must then be concrete).
  ``previous``: the last plan's nodes (-1 padded), whose route ahead ``cfg.hysteresis`` favours (None:
  no last plan). ``belief``: the (E,) p kept from earlier replans (``cfg.judgement``; None: none
  judged yet); the result's ``belief`` is the updated one (None where ``cfg.judgement`` is
  "none"). ``terrain``: the rollout's HeightField, which ``cfg.fields="terrain"`` judges on.
  ``turn_backs``: the rollout's turn-backs so far (``cfg.commit_after``, ``cfg.give_up_after``;
  None: none counted). The plan's cost is under the scaled costs."""
  a_all, b_all = edge_bins.oriented_edges(
      graph, robot_xy
  )  # once: the fields and the judge share them
  every = _every_field(
      graph, points, valid, robot_xy, ref_z, edge_cfg, cfg, bins, terrain, (a_all, b_all)
  )
  keep = (cfg.hysteresis > 0 or cfg.commit_after > 0) and previous is not None
  h = route_hysteresis(cfg, turn_backs)
  scale = route_scale(graph, previous, start, h) if keep else None
  optimistic = graph.edge_length * scale if keep else graph.edge_length
  scaled = lambda c, eids=None: (c * (scale if eids is None else scale[eids])) if keep else c

  def judge(eids):  # (p, observed) of edges eids from the current memory
    a, b = a_all[eids], b_all[eids]
    if every is not None:
      f = edges.EdgeField(every.heights[eids], every.counts[eids], every.n_points[eids])
    else:
      f = jax.vmap(lambda aa, bb: edges.edge_heightfield(points, valid, aa, bb, ref_z, edge_cfg))(
          a, b
      )
    dist = jax.vmap(lambda aa, bb: edges.segment_distance(robot_xy[None], aa, bb)[0])(a, b)
    if cfg.judge_distance >= 0:  # every edge judged as if the robot stood this far from it
      dist = jnp.full_like(dist, cfg.judge_distance)
    return batched_predict(model, f.heights, f.counts, dist), f.n_points >= cfg.min_points

  def evaluate(eids, mask):
    p, seen = judge(eids)
    return scaled(edge_costs(p, graph.edge_length[eids], seen, cfg), eids)

  est, ev, new_belief, k = _known_costs(
      graph, every, robot_xy, (a_all, b_all), optimistic, judge, evaluate, belief, scaled, cfg
  )
  res = planner.lazy_plan(
      graph,
      start,
      goal,
      optimistic,
      evaluate,
      max_path_len=max_path_len,
      heuristic_weight=1.0 - h if keep else 1.0,
      max_rounds=cfg.max_rounds,
      eval_batch=min(int(cfg.eval_batch), max_path_len - 1),
      evaluated=ev,
      cost_estimate=est,
      search=cfg.search,
  )
  plan = res.plan
  if cfg.refuse_blocked:  # the best route crosses a blocked edge: no acceptable route
    limit = scaled(graph.edge_length * (1.0 + cfg.risk_weight) + 0.5 * cfg.block_cost)
    plan = plan._replace(found=plan.found & ~crosses_above(plan, res.cost_estimate, limit))
  if cfg.give_up_after > 0 and turn_backs is not None:  # oscillating: no acceptable route
    plan = plan._replace(found=plan.found & (jnp.asarray(turn_backs) < cfg.give_up_after))
  return res._replace(plan=plan, evaluations=res.evaluations + k, belief=new_belief)


def _every_field(
    graph, points, valid, robot_xy, ref_z, edge_cfg, cfg: NavConfig, bins, terrain, oriented
):
  """Every edge's field: on the terrain (``fields="terrain"``), binned from the memory in one
  pass (``binning="once"``; ``bins`` built where not given: a concrete graph's index), or None
  (``"per_edge"``: each judged edge bins the memory itself)."""
  if cfg.fields == "terrain":
    if terrain is None:
      raise ValueError("superedge_plan: fields='terrain' needs the rollout's terrain")
    return terrain_fields(terrain, *oriented, ref_z, edge_cfg)
  if cfg.binning != "once":
    return None
  bins = edge_bins.build_edge_bins(graph, edge_cfg) if bins is None else bins
  return edge_bins.all_edge_fields(
      bins, graph, points, valid, robot_xy, ref_z, edge_cfg, oriented=oriented
  )


def _known_costs(
    graph, every, robot_xy, oriented, optimistic, judge, evaluate, belief, scaled, cfg
):
  """What is known before LazySP's first plan: ``(est, ev, belief, k)``, the costs and
  judged-or-settled mask (None, None where nothing is), the belief, and the prefetch size."""
  a_all, b_all = oriented
  est, ev, new_belief = None, None, None
  if cfg.settle_unobserved:  # their cost is known without the classifier: nothing to judge
    ev = every.n_points < cfg.min_points
    unseen = edge_costs(
        jnp.zeros_like(graph.edge_length), graph.edge_length, jnp.zeros_like(ev), cfg
    )
    est = jnp.where(ev, scaled(unseen), optimistic).astype(jnp.float32)
  k = min(int(cfg.prefetch), graph.num_edges)
  if k > 0:  # the edges nearest the robot (observed ones first where settled), judged in one batch
    d = jax.vmap(lambda aa, bb: edges.segment_distance(robot_xy[None], aa, bb)[0])(a_all, b_all)
    near = jax.lax.top_k(-d if ev is None else -jnp.where(ev, d + 1e6, d), k)[1]
    est = optimistic.astype(jnp.float32) if est is None else est
    ev = jnp.zeros((graph.num_edges,), bool) if ev is None else ev
    if not cfg.settle_unobserved:
      est = est.at[near].set(evaluate(near, jnp.ones((k,), bool)))
    else:  # the belief: the p judged now where observed, the kept one elsewhere ("none": none)
      est, new_belief = _judge_with_belief(graph, near, judge, ev, est, belief, scaled, cfg)
    ev = ev.at[near].set(True)
  return est, ev, new_belief, k


def crosses_above(plan: planner.Plan, cost, limit) -> jax.Array:
  """() bool: an edge of ``plan`` costs more than its ``limit`` (E,)."""
  pe = jnp.maximum(plan.edges, 0)
  return jnp.any((plan.edges >= 0) & (cost[pe] > limit[pe]))


def _judge_with_belief(graph, near, judge, ev, est, belief, scaled, cfg: NavConfig):
  """The prefetch batch ``near`` judged, the belief updated from it, and the costs ``est`` of
  every edge the belief knows (judged now, or unobserved now and judged before):
  ``(est, belief)``. ``ev``: the edges settled as unobserved."""
  nan = jnp.full((graph.num_edges,), jnp.nan, jnp.float32)
  old = nan if belief is None or cfg.judgement == "none" else belief
  p_near, seen_near = judge(near)
  judged = jnp.zeros((graph.num_edges,), bool).at[near].set(seen_near)
  p_all = jnp.zeros((graph.num_edges,), jnp.float32).at[near].set(p_near)
  new_belief = update_belief(old, p_all, judged, cfg)
  known = ~jnp.isnan(new_belief)
  cost = edge_costs(jnp.nan_to_num(new_belief), graph.edge_length, known, cfg)
  return jnp.where(judged | (ev & known), scaled(cost), est), new_belief


def superedge_planner(model: EdgeModel, edge_cfg: edges.EdgeConfig, cfg: NavConfig = NavConfig()):
  """A planner of the rollout env (``superedge_jax.rollout.env.Planner``): one SuperEdge replan
  (:func:`superedge_plan`) from the robot's point memory; the evaluations it made are the
  number of edges it judged. ``params`` given to the planner stand for ``model.params`` (the
  rollout env passes its ``planner_params``, an argument of the compiled collector); the planner's
  ``belief`` (see :func:`superedge_plan`) comes back updated, or as given."""
  cfg = cfg.validate()
  cache = {}  # the edge index of each graph (a concrete one: the rollout env's)

  def plan(
      graph: Graph,
      memory,
      xy,
      ref_z,
      start,
      goal,
      max_path_len: int,
      previous=None,
      params=None,
      belief=None,
      terrain=None,
      turn_backs=None,
  ):
    m = model if params is None else model._replace(params=params)
    bins = None
    if cfg.binning == "once" and cfg.fields == "memory":
      if id(graph) not in cache:
        cache[id(graph)] = (graph, edge_bins.build_edge_bins(graph, edge_cfg))
      bins = cache[id(graph)][1]
    res = superedge_plan(
        graph,
        memory.points,
        memory.valid,
        xy,
        ref_z,
        start,
        goal,
        m,
        edge_cfg,
        cfg,
        max_path_len=max_path_len,
        bins=bins,
        previous=previous,
        belief=belief,
        terrain=terrain,
        turn_backs=turn_backs,
    )
    return res.plan, res.evaluations, belief if res.belief is None else res.belief

  return plan


def plan_envs(plan_one: Callable, args, env_batch: int = 0):
  """``plan_one`` (one robot's replan) over the leading axis of every array in ``args``:
  vmapped over all robots at once (``env_batch`` 0), or ``lax.map`` over batches of
  ``env_batch`` robots. Under ``vmap`` LazySP's while loop runs until the slowest robot's plan
  is valid and every round's A* as long as the slowest robot's; in batches each batch stops
  with its own slowest robot (1: each robot on its own), which pays where the rounds differ
  and the device has no width to spare (a CPU)."""
  if int(env_batch) < 0:
    raise ValueError(f"env_batch must be >= 0 (0: every robot at once), got {env_batch!r}")
  if not env_batch:
    return jax.vmap(plan_one)(*args)
  return jax.lax.map(lambda x: plan_one(*x), tuple(args), batch_size=int(env_batch))
