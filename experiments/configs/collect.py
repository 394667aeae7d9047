"""Config for experiments/collect.py (SuperEdge data collection).

Defaults: a GPU-sized collection. CPU smoke: --config.collect.num_envs=2
--config.collect.replans_per_chunk=4 --config.num_chunks=1.
"""
import ml_collections


def get_config():
  c = ml_collections.ConfigDict()
  c.out = "runs/collect/dataset"
  c.num_chunks = 10
  c.seed = 0
  c.policy = ""                 # locomotion policy .npz ("" = the shipped policy; "zero": standing stand-in)
  c.compile_cache = ""          # persistent XLA cache ("" = ~/.cache/superedge_jax/jax)
  c.collect = ml_collections.ConfigDict({
      "num_envs": 4096, "terrain": "train", "replans_per_chunk": 40, "control_per_replan": 50,
      "lidar_every": 25, "sample_every": 5, "lookahead_edges": 4, "rollout_timeout_s": 60.0,
      "stuck_window_s": 6.0, "stuck_progress": 0.3, "max_path_len": 64,
  })
  c.lidar = ml_collections.ConfigDict({
      "channels": 16, "min_elevation_deg": -15.0, "max_elevation_deg": 15.0, "azimuth_steps": 180,
      "rate_hz": 10.0, "min_range": 0.3, "max_range": 10.0, "range_noise": 0.0, "dropout": 0.0,
  })
  c.memory = ml_collections.ConfigDict({"capacity": 16384, "policy": "ring", "voxel_size": 0.1, "table_factor": 4})
  c.edges = ml_collections.ConfigDict({
      "half_side": 1.0, "grid": 16, "frame": "world", "fill": 0.0, "corridor_width": 0.4,
      "min_samples": 3, "fall_cost": 10000.0,
  })
  c.graph = ml_collections.ConfigDict({"num_nodes": 400, "k": 8, "margin": 0.5, "goal_band": 1.5,
                                       "start_radius": 1.0, "scramble_seed": -1})
  c.tracker = ml_collections.ConfigDict({"lookahead": 0.8, "max_speed": 0.8, "max_yaw_rate": 1.0,
                                         "goal_tolerance": 0.5})
  c.fall = ml_collections.ConfigDict({"max_tilt_deg": 60.0, "contact_margin": 0.02, "knee_contact": True})
  return c
