"""Simulation: terrains, the ANYmal C scene in MuJoCo / MJX, and the locomotion policy.

In: terrain distributions (``terrains/*.json``), PRNG keys, joint targets.
Out: height fields (``terrain.HeightField``), the C and MJX models of the robot on them
(``scene.Scene``), physics steps, the fall rule, the Brax joystick env and the shipped
policy (``locomotion.load_policy``), the actuators' energy and speed-tracking error
(``effort``).
"""
