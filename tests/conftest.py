import os

os.environ["HF_HUB_OFFLINE"] = "1"  # always: a test must never reach the hub
os.environ.setdefault("MUJOCO_GL", "egl")
