"""The ANYmal C scene on a height-field terrain, for MuJoCo and MJX."""

from superedge_jax.sim.scene.builder import (
    Scene,
    SceneConfig,
    batched_step,
    build_scene,
    check_distribution,
    check_heights,
    hfield_data,
    kinematics,
    scene_config_for,
    scene_xml,
    set_terrain,
    standing_data,
    step_n,
    widened,
    with_terrain,
)
from superedge_jax.sim.scene import anymal_c
