"""Evaluating a locomotion policy over (terrain family x difficulty): fall rate in fixed-length
episodes, forward-speed and yaw-rate tracking errors, and the stall rate (episodes that did not
fall but covered under half the commanded forward distance: the "stuck" failure of data
collection). With ``distribution_components`` it evaluates the components of a terrain
distribution instead (each with its own parameters and name), and their weighted mean per
difficulty. One jitted ``lax.scan`` over control steps, ``vmap`` over all envs of all table
cells at once."""

from __future__ import annotations

import dataclasses
from typing import Mapping, NamedTuple, Optional, Sequence, Tuple

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
from mujoco import mjx

from superedge_jax.core import sections
from superedge_jax.sim import scene as sim_scene
from superedge_jax.sim import terrain as sim_terrain
from superedge_jax.sim.locomotion import env as locomotion_env
from superedge_jax.sim.locomotion import fall
from superedge_jax.sim.rotations import quat_to_mat
from superedge_jax.sim.scene import anymal_c


@dataclasses.dataclass(frozen=True)
class EvalConfig:
  """The locomotion policy evaluation's families, difficulties, episodes and commands."""

  families: Sequence[str] = (
      "flat",
      "fractal",
      "bumps",
      "stairs",
      "slopes",
      "periodic_bumps",
      "pits",
  )
  difficulties: Sequence[float] = (0.1, 0.3, 0.6, 1.0)
  envs_per_cell: int = 128
  seconds: float = 20.0
  max_speed: float = 1.0
  min_speed: float = 0.0  # forward commands uniform in [min_speed, max_speed]
  max_yaw_rate: float = 0.5
  half_extent: float = 25.0  # big enough that 20 s at 1 m/s stays on the terrain
  warmup_s: float = 1.0  # tracking errors ignore the first second
  stall_min_speed: float = 0.3  # stalls are judged on episodes commanded at least this fast
  stall_fraction: float = 0.5  # stalled: forward progress under this share of the commanded
  seed: int = 0
  # {family: params} over the defaults
  family_params: Optional[Mapping[str, Mapping[str, float]]] = None
  # (name, family, params, weight) per evaluated terrain; when set, it replaces ``families`` and
  # ``family_params`` (``distribution_components`` builds it from a terrain distribution)
  components: Optional[Sequence[Tuple[str, str, Mapping, float]]] = None


def distribution_components(
    dist: sim_terrain.TerrainDistribution,
) -> Tuple[Tuple[str, str, Mapping, float], ...]:
  """``EvalConfig.components`` for every component of ``dist``: its name, family, parameters
  and weight (its difficulty range is not used: the evaluation sets the difficulties)."""
  return tuple((c.name, c.family, c.param_dict, float(c.weight)) for c in dist.components)


def _weighted_rows(rows, comps, difficulties):
  """Per difficulty, the component rows' means weighted by component weight (flat's one row
  stands for every difficulty)."""
  weight = {name: w for name, _, _, w in comps}
  out = []
  for diff in difficulties:
    sel = [r for r in rows if r["difficulty"] == float(diff) or r["family"] == "flat"]
    ws = np.array([weight[r["component"]] for r in sel])
    row = {
        "family": "weighted",
        "component": "weighted",
        "difficulty": float(diff),
        "episodes": int(sum(r["episodes"] for r in sel)),
    }
    for k in ("fall_rate", "stall_rate", "failure_rate", "forward_speed_error", "yaw_rate_error"):
      row[k] = float(np.sum(ws * np.array([r[k] for r in sel])) / ws.sum())
    out.append(row)
  return out


def _components(cfg: EvalConfig) -> tuple:
  """The evaluated (name, family, params, weight) components, after checking the config."""
  if cfg.components is not None:
    comps = tuple(cfg.components)
    names = [c[0] for c in comps]
    if not comps or len(set(names)) != len(names):
      raise ValueError(
          f"EvalConfig.components needs one or more components with distinct names, got {names}"
      )
    if cfg.family_params:
      raise ValueError(
          "EvalConfig takes family_params or components, not both (a component carries its params)"
      )
    if any(not (isinstance(c[3], (int, float)) and c[3] > 0) for c in comps):
      raise ValueError(f"EvalConfig.components weights must be > 0, got {[c[3] for c in comps]}")
  else:
    unknown = sorted(set(cfg.family_params or {}) - set(cfg.families))
    if unknown:
      raise ValueError(
          f"EvalConfig.family_params names families {unknown} that are not evaluated ({cfg.families})"
      )
    comps = tuple((f, f, dict((cfg.family_params or {}).get(f, {})), 1.0) for f in cfg.families)
  if not 0 <= cfg.min_speed <= cfg.max_speed:
    raise ValueError(
        f"EvalConfig needs 0 <= min_speed <= max_speed, got {cfg.min_speed!r}, {cfg.max_speed!r}"
    )
  if not 0 < cfg.stall_fraction <= 1 or not cfg.stall_min_speed >= 0:
    raise ValueError(
        f"EvalConfig.stall_fraction must be in (0, 1] and stall_min_speed >= 0, got "
        f"{cfg.stall_fraction!r}, {cfg.stall_min_speed!r}"
    )
  return comps


def _cell_rows(cells, fam_idx, fell, stalled, err, has) -> list:
  """One row per evaluated (component, difficulty) cell."""
  rows = []
  for ci, ((name, fam, _, _), diff) in enumerate(cells):
    m = fam_idx == ci
    good = m & has
    rows.append(
        {
            "family": fam,
            "component": name,
            "difficulty": float(diff),
            "episodes": int(m.sum()),
            "fall_rate": float(fell[m].mean()),
            "stall_rate": float(stalled[m].mean()),
            "failure_rate": float((fell | stalled)[m].mean()),
            "forward_speed_error": float(err[good, 0].mean()) if good.any() else float("nan"),
            "yaw_rate_error": float(err[good, 1].mean()) if good.any() else float("nan"),
        }
    )
  return rows


def evaluate_policy(policy, cfg: EvalConfig = EvalConfig(), log=print):
  """One row per (terrain, difficulty) (flat: one row): fall, stall and failure rates, mean
  |vx| and |wz| errors; with ``cfg.components``, one more row per difficulty ("weighted"): the
  component rows' means weighted by the components' weights."""
  comps = _components(cfg)
  bounds = [sim_terrain.height_bounds(fam, params) for _, fam, params, _ in comps]
  # the scene's height range widened to hold every evaluated family at difficulty 1
  scene = sim_scene.build_scene(
      sim_scene.widened(
          sim_scene.SceneConfig(size=(cfg.half_extent, cfg.half_extent)),
          min(b[0] for b in bounds),
          max(b[1] for b in bounds),
      )
  )
  env = locomotion_env.AnymalJoystick(scene)
  sc = scene.cfg
  shape = sim_terrain.grid_shape(sc.size, sc.cell)
  cells = [
      (c, d)
      for c in comps
      for d in cfg.difficulties
      if not (c[1] == "flat" and d != cfg.difficulties[0])
  ]
  n = cfg.envs_per_cell
  fam_idx = np.repeat(np.arange(len(cells)), n)
  keys = jax.random.split(jax.random.key(cfg.seed), len(cells) * n * 3).reshape(len(cells), n, 3)

  def terrain(ci):
    (_, fam, params, _), diff = cells[ci]
    params = dict(params)
    return jax.vmap(lambda k: sim_terrain.generate(fam, k, diff, shape, sc.size, sc.cell, params))(
        keys[ci, :, 0]
    )

  heights = jnp.concatenate([jax.jit(lambda ci=ci: terrain(ci))() for ci in range(len(cells))])
  sim_scene.check_heights(heights, sc)
  hdata = jax.vmap(lambda h: sim_scene.hfield_data(h, sc))(heights)
  ck = keys[:, :, 1].reshape(-1)
  u = jax.vmap(lambda k: jax.random.uniform(k, (3,)))(ck)
  cmd = jnp.stack(
      [
          cfg.min_speed + u[:, 0] * (cfg.max_speed - cfg.min_speed),
          jnp.zeros_like(u[:, 0]),
          (2 * u[:, 1] - 1) * cfg.max_yaw_rate,
      ],
      1,
  )
  yaw0 = (2 * u[:, 2] - 1) * jnp.pi
  steps = int(round(cfg.seconds / (env.cfg.n_substeps * sc.timestep)))
  warm = int(round(cfg.warmup_s / (env.cfg.n_substeps * sc.timestep)))

  def run_one(hd, c, yaw, key):
    return command_rollout(env, policy, hd, c, yaw, key, steps, warm)

  run = jax.jit(jax.vmap(run_one))
  res = run(hdata, cmd, yaw0, keys[:, :, 2].reshape(-1))
  fell, err, has = np.asarray(res.fell), np.asarray(res.err), np.asarray(res.has_steps)
  vx = np.asarray(cmd[:, 0])
  judged = vx >= cfg.stall_min_speed
  stalled = judged & ~fell & (np.asarray(res.progress) < cfg.stall_fraction * vx * cfg.seconds)
  rows = _cell_rows(cells, fam_idx, fell, stalled, err, has)
  if cfg.components is not None:
    rows += _weighted_rows(rows, comps, cfg.difficulties)
  for r in rows:
    log(
        f"{r['component']:15s} difficulty {r['difficulty']:4.2f}: fall rate {r['fall_rate']:5.1%}  "
        f"stall {r['stall_rate']:5.1%}  "
        f"|vx err| {r['forward_speed_error']:.3f} m/s  |wz err| {r['yaw_rate_error']:.3f} rad/s"
    )
  return rows


class CommandRollout(NamedTuple):
  """One evaluation episode's fall, tracking errors, final position and forward progress."""

  fell: jax.Array  # () bool
  err: jax.Array  # (2,) mean |vx error|, |wz error| over the steps after the warm-up while upright
  has_steps: jax.Array  # () bool: any such step exists
  xy: jax.Array  # (2,) final base xy
  progress: (
      jax.Array
  )  # () forward progress: integral of the base-frame forward speed while upright, m


def command_rollout(
    env: locomotion_env.AnymalJoystick,
    policy,
    hdata,
    command,
    yaw,
    key,
    steps: int,
    warmup_steps: int = 0,
) -> CommandRollout:
  """One env from the standing pose at the terrain centre (heading ``yaw``) driven by
  ``policy`` under a fixed ``command`` (vx, vy, wz) for ``steps`` control steps.
  Jittable; vmap over envs. Sliding backwards counts against ``progress``."""
  scene = env.scene
  sc = scene.cfg
  default = jnp.asarray(anymal_c.STANDING_JOINTS, jnp.float32)
  m = sim_scene.with_terrain(env.sys, hdata)
  hf = fall.heightfield_from_hdata(hdata, sc)
  q = jnp.asarray(scene.qpos_standing, jnp.float32).at[2].add(0.02)
  q = q.at[3:7].set(jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)]))
  d = mjx.forward(m, mjx.make_data(m).replace(qpos=q, ctrl=default))

  ctrl_dt = env.cfg.n_substeps * sc.timestep

  def step(carry, t):
    d, last, fell, prog, k = carry
    k, kn = jax.random.split(k)
    obs = locomotion_env.observation(d, last, command, default, kn, env.cfg.obs_noise)
    act = policy(obs)
    d2 = d.replace(ctrl=default + env.cfg.action_scale * act)
    d2 = sim_scene.step_n(m, d2, env.cfg.n_substeps)
    f = env.fallen(hf, d2) | ~jnp.all(jnp.isfinite(d2.qpos))
    fell2 = fell | f
    R = quat_to_mat(d2.qpos[3:7])
    v = R.T @ d2.qvel[0:3]
    ok = (~fell2) & (t >= warmup_steps)
    err = jnp.array([jnp.abs(v[0] - command[0]), jnp.abs(d2.qvel[5] - command[2])])
    err = jnp.where(ok, err, 0.0)  # not "* ok": a state that blew up after a fall is NaN
    prog = prog + jnp.where(fell2, 0.0, v[0] * ctrl_dt)
    return (d2, act, fell2, prog, k), (err, ok)

  init = (d, jnp.zeros(12), jnp.bool_(False), jnp.float32(0), key)
  (d, _, fell, prog, _), (err, ok) = jax.lax.scan(step, init, jnp.arange(steps))
  cnt = jnp.maximum(jnp.sum(ok), 1)
  return CommandRollout(fell, jnp.sum(err, 0) / cnt, jnp.sum(ok) > 0, d.qpos[:2], prog)


def get_config() -> ml_collections.ConfigDict:
  """The config of ``experiments/eval_policy.py``: :class:`EvalConfig`'s defaults (the one
  source) with the families and difficulties as comma lists, ``params`` a JSON object
  ``{family: {param: value}}`` over the family defaults, ``distribution`` ("" none: evaluate
  that terrain distribution's components, with their params, instead of ``families``),
  ``policy`` ("" the shipped one) and ``out`` ("" print only)."""
  d = EvalConfig()
  return sections.to_section(
      d,
      exclude=("family_params", "components"),
      families=",".join(d.families),
      difficulties=",".join(f"{x:g}" for x in d.difficulties),
      params="{}",
      distribution="",
      policy="",
      out="",
  )


def config_from_dict(c) -> EvalConfig:
  """The :class:`EvalConfig` of a :func:`get_config` config; one ValueError naming the key."""
  import json

  try:
    params = json.loads(c["params"])
  except json.JSONDecodeError as e:
    raise ValueError(f"config.params is not JSON ({e}): {c['params']!r}") from None
  parse = {"difficulties": sections.comma_list(float, 1), "families": sections.comma_list(str)}
  cfg = sections.from_section(
      EvalConfig, c, "config", parse, ignore=("params", "distribution", "policy", "out")
  )
  comps = None
  if c["distribution"]:
    if params or cfg.families != EvalConfig().families:
      raise ValueError(
          "config.distribution takes its components' families and params; leave config.families "
          "and config.params at their defaults"
      )
    comps = distribution_components(sim_terrain.load_distribution(c["distribution"]))
  return dataclasses.replace(cfg, family_params=params, components=comps)


def evaluate_and_write(c) -> list:
  """The evaluation table of a :func:`get_config` config, written to ``c.out`` where set."""
  from superedge_jax.sim.locomotion import load_policy

  cfg = config_from_dict(c)
  policy, meta = load_policy(c.policy or None)
  rows = evaluate_policy(policy, cfg)
  if c.out:
    import json

    with open(c.out, "w") as f:
      json.dump(
          {
              "policy": meta,
              "params": cfg.family_params,
              "distribution": c.distribution or None,
              "rows": rows,
          },
          f,
          indent=2,
      )
  return rows
