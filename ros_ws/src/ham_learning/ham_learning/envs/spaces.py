"""The spaces of `HapticGlance-v0`, shared by the cached and the live backend.

Action (ap_gym style, a dict): `action` = the next glance pose (x, phi / 0.3 pi) in
Box(-1, 1, (2,)), `prediction` = the agent's logits over the objects. Observation: the
glance's 16 x 16 pressure image (normalised pressure [0, 1]; all zero when the glance failed),
the pose it was taken at, its ExecuteGlance outcome (NONE before the first glance) and the time
step (-1 at reset, 1 after the last glance), as ap_gym's image environments report it.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

TAXELS = (16, 16)
NUM_OUTCOMES = 10   # ExecuteGlance outcomes 0..9 (SUCCESS ... CANCELED, STALLED)
NO_GLANCE = NUM_OUTCOMES  # the outcome before the first glance of an episode
ACTION_REGULARISATION = 1e-3  # ap_gym's base reward: -1e-3 |action|


def observation_space() -> gym.spaces.Dict:
    return gym.spaces.Dict({
        "pressure": gym.spaces.Box(0.0, 1.0, TAXELS, np.float32),
        "pose": gym.spaces.Box(-1.0, 1.0, (2,), np.float32),
        "outcome": gym.spaces.Discrete(NUM_OUTCOMES + 1),
        "time_step": gym.spaces.Box(-1.0, 1.0, (), np.float32),
    })


def pose_space() -> gym.spaces.Box:
    return gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


def time_step(t: int, glances: int) -> float:
    """ap_gym's normalised time: -1 at reset, +1 after the last glance."""
    return t / glances * 2.0 - 1.0


def check_pose(pose: np.ndarray) -> np.ndarray:
    """The pose as float32, refused (not clipped) when outside the space: a glance command."""
    pose = np.asarray(pose, dtype=np.float32)
    if pose.shape[-1:] != (2,) or not np.all(np.isfinite(pose)) or np.any(np.abs(pose) > 1.0):
        raise ValueError(f"glance pose must be finite (x, phi/0.3pi) in [-1, 1]^2, got {pose}")
    return pose
