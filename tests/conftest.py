import os

# headless offscreen rendering for the main job's video (mujoco reads this at import)
os.environ.setdefault("MUJOCO_GL", "egl")
