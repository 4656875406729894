"""The excavator-rl simulator as gymnasium environments, stepped in Rust, and its policies.

    env = gymnasium.make("excavator_rl/Excavator-v0", config="td3_independent")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    policy = excavator_rl.load_policy("td3_independent")    # a shipped name or a file
    action = policy(obs)                                     # what `excavator-rl act` prints

`config` is a config file, a preset name (as `excavator-rl train --config NAME`) or TOML text;
`overrides` are `--set`-style `section.key=value` strings, validated as the CLI validates them.
`excavator_rl.ExcavatorEnv` and `excavator_rl.VectorEnv` are the classes `gymnasium.make` and
`gymnasium.make_vec(..., vectorization_mode="vector_entry_point")` build.
"""

from ._core import __version__
from ._env import ExcavatorEnv, VectorEnv, evaluate
from ._policy import Policy, load_policy

__all__ = ["ExcavatorEnv", "VectorEnv", "evaluate", "Policy", "load_policy", "ENV_ID", "__version__"]

ENV_ID = "excavator_rl/Excavator-v0"


def _register():
    """gymnasium's registry entry, made on import (as gymnasium's own and third-party
    packages register theirs)."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="excavator_rl._env:make_env",
            vector_entry_point="excavator_rl._env:VectorEnv",
        )


_register()
del _register
