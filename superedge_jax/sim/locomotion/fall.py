"""The fall rule, in one place: used by the locomotion environment (termination) and by
data collection (the label). A robot has fallen when

- its base tilts past ``max_tilt_deg`` from upright, or
- any base collision sphere comes within ``contact_margin`` of the terrain (belly/side
  contact), or
- any knee sphere touches the terrain (``knee_contact``; thigh/knee on the ground).

Clearances are measured geometrically against the env's own height field (sphere centre
height minus the surface height below it minus the radius), so the rule does not depend on
the contact solver's output layout.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from superedge_jax.sim.terrain.heightfield import HeightField, grid_shape, height_at


@dataclasses.dataclass(frozen=True)
class FallConfig:
  """The fall rule: base tilt limit and which bodies touching the ground count as a fall."""

  max_tilt_deg: float = 60.0  # a base tilted more than this has fallen, deg
  contact_margin: float = 0.02  # a base or knee geom this near the ground touches it, m
  knee_contact: bool = True  # a knee touching the ground counts as a fall

  def validate(self):
    if not 0 < self.max_tilt_deg < 180:
      raise ValueError(f"fall max_tilt_deg must be in (0, 180), got {self.max_tilt_deg}")
    return self


def heightfield_from_hdata(hdata, scene_cfg) -> HeightField:
  """The world-metre HeightField of one env from its flat normalised ``hfield_data``."""
  rows, cols = grid_shape(scene_cfg.size, scene_cfg.cell)
  h = hdata.reshape(rows, cols) * (scene_cfg.z_max - scene_cfg.z_min) + scene_cfg.z_min
  return HeightField(h, tuple(scene_cfg.size), scene_cfg.cell)


def clearance(hf: HeightField, centres, radii):
  """Gap between spheres (centres (K, 3), radii (K,)) and the surface below them."""
  ground = jax.vmap(lambda p: height_at(hf, p[0], p[1]))(centres)
  return centres[:, 2] - ground - radii


def up_z(quat):
  """World z component of the base's z axis, from its (w, x, y, z) quaternion."""
  return 1.0 - 2.0 * (quat[1] ** 2 + quat[2] ** 2)


def fell(
    hf: HeightField,
    base_quat,
    base_centres,
    base_radii,
    knee_centres,
    knee_radii,
    cfg: FallConfig = FallConfig(),
) -> jax.Array:
  tilt = up_z(base_quat) < jnp.cos(jnp.deg2rad(cfg.max_tilt_deg))
  body = jnp.min(clearance(hf, base_centres, base_radii)) < cfg.contact_margin
  knee = jnp.min(clearance(hf, knee_centres, knee_radii)) < cfg.contact_margin
  return tilt | body | (knee & cfg.knee_contact)
