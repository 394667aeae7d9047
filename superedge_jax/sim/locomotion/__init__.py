"""ANYmal C locomotion: the Brax joystick env, the fall rule, and the shipped policy."""

from superedge_jax.sim.locomotion.fall import FallConfig, fell
from superedge_jax.sim.locomotion.policy_io import load_policy, policy_by_name, save_policy
from superedge_jax.sim.locomotion.env import observation  # the observation builder the policy expects
