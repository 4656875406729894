"""The gymnasium environments (one excavator, a vector of them) and `evaluate`, on the Rust
core."""

import json

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from . import _core

DEFAULT_CONFIG = "td3_independent"


class ExcavatorEnv(gym.Env):
    """One excavator: observation laid out as `obs_layout` (a model file's layout), actions in
    [-1, 1] for swing, boom, arm and bucket. `info` holds the reward's terms (`reward_terms`: the
    independent reward's per-joint terms, which sum to the reward) and its logged components
    (named as the columns of a run's progress.csv)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, config=DEFAULT_CONFIG, overrides=None, render_mode=None):
        self._env = _core.Env(config, _overrides(overrides))
        self.obs_layout = json.loads(self._env.obs_layout)
        self.config = self._env.config
        # the env truncates its episodes itself at the config's episode length
        self.max_episode_steps = self._env.max_episode_steps
        n = self._env.obs_dim
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.component_names = list(self._env.component_names)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: expected None or 'rgb_array'")
        self.render_mode = render_mode

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        # the episode's seed: the given one (as the CLI's env.reset(seed)), else from np_random
        episode_seed = seed if seed is not None else int(self.np_random.integers(0, 2**63))
        return self._env.reset(episode_seed), {}

    def step(self, action):
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (4,):
            raise ValueError(f"action: expected shape (4,), got {action.shape}")
        action = np.ascontiguousarray(action)
        obs, reward, terminated, truncated, terms, components = self._env.step(action)
        info = {"reward_terms": terms, **dict(zip(self.component_names, components))}
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return _side_view(self._env.points())


def make_env(config=DEFAULT_CONFIG, overrides=None, render_mode=None):
    """gymnasium.make's entry point: an `ExcavatorEnv` under a `TimeLimit` at its config's
    episode length (where it truncates anyway), so `env.spec.max_episode_steps` is the
    config's."""
    env = ExcavatorEnv(config, overrides, render_mode)
    return gym.wrappers.TimeLimit(env, env.max_episode_steps)


def _side_view(points, size=256):
    """An RGB image (size, size, 3) of the arm in its swing plane: boom tip, bucket pivot and
    bucket tip as a grey polyline from the swing axis, the target as a red square; 10 m wide."""
    img = np.full((size, size, 3), 255, np.uint8)
    scale = size / 10.0

    def px(p):
        r, z = np.hypot(p[0], p[1]), p[2]
        return int(r * scale), int(size * 0.6 - z * scale)

    chain = [(0.0, 0.0, 1.5)] + list(points[:3])
    for a, b in zip(chain, chain[1:]):
        (x0, y0), (x1, y1) = px(a), px(b)
        for t in np.linspace(0.0, 1.0, 64):
            x, y = int(x0 + t * (x1 - x0)), int(y0 + t * (y1 - y0))
            if 0 <= x < size and 0 <= y < size:
                img[max(y - 1, 0):y + 2, max(x - 1, 0):x + 2] = (90, 90, 90)
    x, y = px(points[3])
    img[max(y - 3, 0):max(y + 4, 0), max(x - 3, 0):max(x + 4, 0)] = (213, 94, 0)
    return img


class VectorEnv(gym.vector.VectorEnv):
    """`num_envs` excavators stepped together in Rust. An episode that ends restarts in the
    same step (gymnasium's same-step autoreset): the returned observation is the new
    episode's first, and `info["final_obs"]` (with the mask `info["_final_obs"]`) holds the
    last observation of the one that ended, which an off-policy learner stores as s'."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs, config=DEFAULT_CONFIG, overrides=None):
        self._env = _core.VecEnv(num_envs, config, _overrides(overrides))
        probe = _core.Env(config, _overrides(overrides))
        self.num_envs = num_envs
        self.obs_layout = json.loads(probe.obs_layout)
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (probe.obs_dim,), np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

    def reset(self, *, seed=None, options=None):
        if seed is None:
            seed = int(np.random.default_rng().integers(0, 2**63))
        elif not isinstance(seed, (int, np.integer)):
            raise ValueError("VectorEnv.reset: seed must be one integer (each env draws from its own stream)")
        return self._env.reset(int(seed)), {}

    def step(self, actions):
        actions = np.asarray(actions, dtype=np.float32)
        if actions.shape != (self.num_envs, 4):
            raise ValueError(f"actions: expected shape ({self.num_envs}, 4), got {actions.shape}")
        actions = np.ascontiguousarray(actions)
        obs, rewards, terminated, truncated, final_obs = self._env.step(actions)
        done = terminated | truncated
        info = {}
        if done.any():
            info = {"final_obs": final_obs, "_final_obs": done}
        return obs, rewards, terminated, truncated, info


def _overrides(overrides):
    """`--set`-style overrides as a list: one string is one override, not its characters."""
    if overrides is None:
        return []
    if isinstance(overrides, str):
        return [overrides]
    out = list(overrides)
    if not all(isinstance(o, str) for o in out):
        raise TypeError("overrides: expected a string or a list of `section.key=value` strings")
    return out


def evaluate(model=None, controller=None, traj="all", config=None, controller_machine=None):
    """The per-path results of `excavator-rl eval --format json` (its `results` list): a policy
    file or shipped name (`model`; default the recommended shipped policy), or
    `controller="ik"`, along `traj` (a name, file or folder, or a list of them), optionally on
    the machine of `config` (a file or preset name); `controller_machine`: the machine the
    controller assumes, the IK one designed on it, a policy's IK view and action map
    (`eval --controller-machine`)."""
    trajs = [traj] if isinstance(traj, str) else list(traj)
    return json.loads(_core.evaluate(model, controller, trajs, config, controller_machine))
