"""The gymnasium binding against the CLI: the same episodes bit for bit, the same evaluation,
gymnasium's own checks, the vector env's autoreset and errors that name what is wrong.

    pip install "./python[test]" && cargo build --release && pytest python/tests
"""

import csv
import io
import json
import subprocess

import gymnasium as gym
import numpy as np
import pytest
from _cli import BIN, ROOT
from gymnasium.utils.env_checker import check_env

import excavator_rl


def cli(*args, stdin=None):
    return subprocess.run([BIN, *args], input=stdin, text=True, check=True, capture_output=True).stdout


def test_gymnasium_check_env():
    env = excavator_rl.ExcavatorEnv(overrides=["env.episode_steps=64"], render_mode="rgb_array")
    check_env(env, skip_render_check=False)
    assert env.observation_space.shape == (sum(e["width"] for e in env.obs_layout),)


def test_fixed_actions_give_the_cli_rollout_bit_for_bit():
    steps, seed = 40, 7
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 4)).astype(np.float32)
    sets = ["env.episode_steps=40"]
    text = cli("rollout", "--config", "td3_independent", "--set", sets[0], "--seed", str(seed),
               stdin="".join(json.dumps([float(a) for a in row]) + "\n" for row in actions))
    rows = list(csv.DictReader(io.StringIO(text)))
    assert len(rows) == steps + 1
    n_obs = sum(c.startswith("obs_") for c in rows[0])
    want_obs = lambda r: np.array([float(r[f"obs_{j}"]) for j in range(n_obs)], np.float32)

    env = excavator_rl.ExcavatorEnv(config="td3_independent", overrides=sets)
    obs, _ = env.reset(seed=seed)
    assert obs.dtype == np.float32 and np.array_equal(obs, want_obs(rows[0]))
    for k, a in enumerate(actions, start=1):
        obs, reward, terminated, truncated, info = env.step(a)
        r = rows[k]
        assert np.array_equal(obs, want_obs(r)), f"step {k}"
        assert reward == float(r["reward"]), f"step {k}"
        assert (terminated, truncated) == (r["terminated"] == "1", r["truncated"] == "1"), f"step {k}"
        assert sum(info["reward_terms"]) == pytest.approx(reward, rel=1e-12, abs=1e-12)
    # the paper's time-out, not a failure: kept apart
    assert truncated and not terminated


def test_config_as_toml_text_and_overrides_are_validated():
    text = (ROOT / "configs" / "td3_independent.toml").read_text()
    env = excavator_rl.ExcavatorEnv(config=text, overrides=["env.episode_steps=8"])
    assert "episode_steps = 8" in env.config
    with pytest.raises(ValueError, match="no_such_key"):
        excavator_rl.ExcavatorEnv(overrides=["env.no_such_key=1"])
    with pytest.raises(ValueError, match="episode_steps"):
        excavator_rl.ExcavatorEnv(overrides=["env.episode_steps=-3"])
    env.reset(seed=0)
    with pytest.raises(ValueError, match="4 finite numbers"):
        env.step(np.array([np.nan, 0, 0, 0], np.float32))


def test_render():
    assert excavator_rl.ExcavatorEnv().render() is None
    env = excavator_rl.ExcavatorEnv(render_mode="rgb_array")
    env.reset(seed=3)
    img = env.render()
    assert img.shape == (256, 256, 3) and img.dtype == np.uint8
    assert (img != 255).any(), "the arm is drawn"


def test_vector_env_autoresets_and_returns_final_obs():
    n, length = 3, 5
    v = excavator_rl.VectorEnv(n, overrides=[f"env.episode_steps={length}"])
    assert isinstance(v, gym.vector.VectorEnv)
    obs, _ = v.reset(seed=11)
    assert obs.shape == (n, v.single_observation_space.shape[0])
    first = obs.copy()
    act = np.zeros((n, 4), np.float32)
    for k in range(1, length + 1):
        obs, rew, term, trunc, info = v.step(act)
        assert rew.shape == (n,) and term.dtype == bool
        if k < length:
            assert not trunc.any() and "final_obs" not in info
    assert trunc.all() and not term.any()
    assert info["_final_obs"].all()
    final = info["final_obs"]
    assert np.isfinite(final).all() and not np.array_equal(final, obs)
    # the same seed gives the same episodes; every env its own
    w = excavator_rl.VectorEnv(n, overrides=[f"env.episode_steps={length}"])
    again, _ = w.reset(seed=11)
    assert np.array_equal(again, first)
    assert not np.array_equal(first[0], first[1])
    # a bad row is refused before any env steps: the vector stays as it was
    bad = np.zeros((n, 4), np.float32)
    bad[n - 1, 0] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        w.step(bad)
    good = w.step(act)[0]
    twin = excavator_rl.VectorEnv(n, overrides=[f"env.episode_steps={length}"])
    twin.reset(seed=11)
    assert np.array_equal(good, twin.step(act)[0])


def test_evaluate_equals_the_cli():
    for kw, args in [({}, []), ({"controller": "ik"}, ["--controller", "ik"]),
                     ({"model": "td3_euclidean"}, ["--model", "td3_euclidean"]),
                     ({"controller": "ik", "controller_machine": "machines/nominal", "config": "robust_links_plus10"},
                      ["--controller", "ik", "--controller-machine", "machines/nominal", "--config", "robust_links_plus10"])]:
        got = excavator_rl.evaluate(traj="all", **kw)
        want = json.loads(cli("eval", "--traj", "all", "--format", "json", *args))["results"]
        assert [g["trajectory"] for g in got] == [w["trajectory"] for w in want]
        for g, w in zip(got, want):
            for key in ("rmse_cm", "max_err_cm", "mean_err_cm"):
                assert abs(g[key] - w[key]) <= 1e-9, (kw, key)
    with pytest.raises(ValueError, match="no_such_path"):
        excavator_rl.evaluate(traj="no_such_path")


def test_actions_of_the_wrong_shape_are_refused_and_strided_ones_taken():
    env = excavator_rl.ExcavatorEnv(config="quick")
    env.reset(seed=1)
    for bad in (np.zeros((2, 2)), np.zeros(5), np.zeros((1, 4))):
        with pytest.raises(ValueError, match="expected shape"):
            env.step(bad)
    wide = np.zeros(8, dtype=np.float32)
    wide[::2] = [0.1, -0.2, 0.3, 0.0]
    a, b = excavator_rl.ExcavatorEnv(config="quick"), excavator_rl.ExcavatorEnv(config="quick")
    a.reset(seed=2), b.reset(seed=2)
    np.testing.assert_array_equal(a.step(wide[::2])[0], b.step(np.array([0.1, -0.2, 0.3, 0.0]))[0])
    venv = excavator_rl.VectorEnv(3, config="quick")
    venv.reset(seed=0)
    for bad in (np.zeros((4, 3)), np.zeros(12), np.zeros((3, 4, 1))):
        with pytest.raises(ValueError, match="expected shape"):
            venv.step(bad)
    venv.step(np.zeros((6, 8), dtype=np.float32)[::2, ::2])  # strided rows and columns


def test_one_override_string_and_config_paths_with_equals(tmp_path):
    env = excavator_rl.ExcavatorEnv(config="quick", overrides="env.episode_steps=77")
    assert "episode_steps = 77" in env.config
    with pytest.raises(TypeError):
        excavator_rl.ExcavatorEnv(config="quick", overrides=[1])
    path = tmp_path / "a=b.toml"
    path.write_text("[env]\nepisode_steps = 33\n")
    assert "episode_steps = 33" in excavator_rl.ExcavatorEnv(config=str(path)).config


def test_evaluate_stops_on_ctrl_c(tmp_path):
    import signal
    import sys
    import time

    # many paths of 4 h each at 20 Hz: seconds of rollouts, checked for Ctrl-C between them
    for i in range(30):
        (tmp_path / f"p{i:02}.csv").write_text("t,x,y,z\n0,6,0,0\n15000,6.5,0,0\n")
    # Python installs its KeyboardInterrupt handler only where SIGINT is not ignored, and a
    # job a script starts in the background inherits it ignored: install it as a terminal would
    code = (
        "import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "import excavator_rl; print('imported', flush=True); "
        f"excavator_rl.evaluate(controller='ik', traj={str(tmp_path)!r})"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline() == "imported\n"
    time.sleep(1.5)
    assert p.poll() is None, "the evaluation ended before the signal"
    sent = time.monotonic()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=10)
    assert time.monotonic() - sent < 2.0, "evaluate went on after Ctrl-C"
    assert "KeyboardInterrupt" in err, err


def test_vector_env_memory_is_bounded_before_building():
    # 65,536 envs with a 499 s dead time would hold about 200 GiB of dead-time lines
    with pytest.raises(ValueError, match=r"VectorEnv: 65536 env\(s\) of this config need about"):
        excavator_rl.VectorEnv(65536, overrides=["actuator.dead_time_s=499"])


def test_a_learned_plant_runs_as_in_the_cli(tmp_path):
    # identify --learned on two excitations of logged_like; a config over its file, and one
    # over the same file without its networks
    logs = []
    for seed in ("0", "2"):
        logs += ["--log", str(tmp_path / f"log{seed}.csv")]
        cli("excite", "--config", "machines/logged_like", "--seed", seed, "--out", logs[-1])
    cli("identify", *logs, "--out", str(tmp_path / "m.toml"), "--learned")
    machine = (tmp_path / "m.toml").read_text()
    line = 'learned = "m.learned.safetensors"'
    assert line in machine
    for name, text in (("learned.toml", machine), ("class.toml", machine.replace(line, ""))):
        (tmp_path / name).write_text('base = "td3_independent.toml"\n' + text)
    actions = np.random.default_rng(1).uniform(-1, 1, (30, 4)).astype(np.float32)
    stdin = "".join(json.dumps([float(a) for a in row]) + "\n" for row in actions)
    sets = ["env.episode_steps=30"]

    def rollout(name):
        text = cli("rollout", "--config", str(tmp_path / name), "--set", sets[0], "--seed", "3", stdin=stdin)
        return list(csv.DictReader(io.StringIO(text)))

    rows = rollout("learned.toml")
    n_obs = sum(c.startswith("obs_") for c in rows[0])
    env = excavator_rl.ExcavatorEnv(config=str(tmp_path / "learned.toml"), overrides=sets)
    env.reset(seed=3)
    for k, a in enumerate(actions, start=1):
        obs, *_ = env.step(a)
        assert np.array_equal(obs, np.array([float(rows[k][f"obs_{j}"]) for j in range(n_obs)], np.float32)), k
    # the networks move the plant: the class alone rolls out otherwise
    assert rollout("class.toml") != rows
