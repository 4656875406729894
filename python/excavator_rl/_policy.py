"""A policy file or shipped model as a callable on numpy observations, run by the Rust core
(no torch): the actions `excavator-rl act` prints, bit for bit."""

import json

import numpy as np

from . import _core


class Policy:
    """`policy(obs)`: the actions (4,) for one observation (obs_dim,) laid out as
    `obs_layout`, or (n, 4) for (n, obs_dim); in [-1, 1] for swing, boom, arm and bucket (a
    residual policy's correction added to the observation's `reference_action`)."""

    def __init__(self, model):
        self._policy = _core.Policy(str(model))
        self.obs_dim = self._policy.obs_dim
        self.obs_layout = json.loads(self._policy.obs_layout)

    def __call__(self, obs):
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim not in (1, 2) or obs.shape[-1] != self.obs_dim:
            raise ValueError(f"observations: expected shape ({self.obs_dim},) or (n, {self.obs_dim}), got {obs.shape}")
        actions = self._policy.act(np.ascontiguousarray(obs.reshape(-1, self.obs_dim)))
        return actions[0] if obs.ndim == 1 else actions


def load_policy(name_or_file):
    """The policy of a policy file, a training checkpoint (its actor) or a shipped model's
    name (`td3_independent`, as `excavator-rl eval --model NAME`)."""
    return Policy(name_or_file)
