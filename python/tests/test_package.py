"""The package as users meet it: gymnasium's registry, a policy without torch equal to
`excavator-rl act` bit for bit, and a namespace of its own names only."""

import importlib.metadata

import gymnasium as gym
import numpy as np
import pytest
from _cli import ROOT, act_cli, logged

import excavator_rl


def test_make_and_make_vec_reach_the_two_env_classes():
    env = gym.make(excavator_rl.ENV_ID, config="quick", overrides=["env.episode_steps=96"])
    assert isinstance(env.unwrapped, excavator_rl.ExcavatorEnv)
    assert env.spec.max_episode_steps == 96
    env.reset(seed=0)
    steps = 0
    while True:
        steps += 1
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            break
    assert steps <= 96 and (terminated or steps == 96)
    vec = gym.make_vec(excavator_rl.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", config="quick")
    assert isinstance(vec, excavator_rl.VectorEnv) and vec.num_envs == 3
    assert vec.reset(seed=1)[0].shape == (3, env.observation_space.shape[0])


@pytest.mark.parametrize("model", ["td3_independent", "td3_independent_adaptive"])
def test_load_policy_acts_as_the_cli_bit_for_bit(model, tmp_path):
    obs, _ = logged(model, tmp_path, every=3)
    want = act_cli(model, obs)
    policy = excavator_rl.load_policy(model)
    assert policy.obs_dim == obs.shape[1] and sum(e["width"] for e in policy.obs_layout) == policy.obs_dim
    got = policy(obs)
    assert got.shape == want.shape and np.array_equal(got, want)
    assert np.array_equal(policy(obs[5]), want[5])
    # the file on disk gives the same policy as the shipped name
    assert np.array_equal(excavator_rl.load_policy(ROOT / "models" / f"{model}.safetensors")(obs), want)


def test_load_policy_errors_name_the_problem():
    with pytest.raises(ValueError, match="did you mean `td3_independent`"):
        excavator_rl.load_policy("td3_independant")
    with pytest.raises(ValueError, match=r"expected shape \(58,\)"):
        excavator_rl.load_policy("td3_independent")(np.zeros(57))
    # a NaN observation came out as a finite action where `act` refuses it
    with pytest.raises(ValueError, match="observation 0: column 0 is NaN, not finite"):
        excavator_rl.load_policy("td3_independent")(np.full(58, np.nan))


def test_namespace_and_version():
    # beside __all__, only the package's own submodules once imported (sweep, torch)
    public = {n for n in dir(excavator_rl) if not n.startswith("_")}
    own = {n for n in public if getattr(getattr(excavator_rl, n), "__name__", "").startswith("excavator_rl.")}
    assert public - own == set(excavator_rl.__all__) - {"__version__"}
    assert own <= {"sweep", "torch"}
    assert excavator_rl.__version__ == importlib.metadata.version("excavator-rl")
