"""Stable-Baselines3 TD3 trained on `excavator_rl.VectorEnv`, evaluated by excavator-rl's own
`eval` on the shipped paths, beside `excavator-rl train` on the same config and budget. Not
part of CI (torch is about 3 GB).

    pip install ./python stable-baselines3 torch safetensors
    python benches/sb3_demo.py --steps 100000 --bin target/release/excavator-rl

SB3's TD3 gets the preset's networks (2 x 64), batch, discount, learning starts and buffer,
and plain TD3 otherwise (the env's scalar reward, the sum of the independent terms, and
Gaussian exploration). Its actor is written as an excavator-rl policy file (the same layers,
ReLU, tanh), so `excavator-rl eval` scores it exactly as it scores its own.
"""

import argparse
import json
import subprocess
import tempfile
import time

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import save_file
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecEnv

import excavator_rl


class Sb3VecEnv(VecEnv):
    """SB3's VecEnv interface over `excavator_rl.VectorEnv` (same-step autoreset; SB3 reads
    the ended episode's last observation from `infos[i]["terminal_observation"]`)."""

    def __init__(self, env, seed):
        self.env, self.first_seed = env, seed
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions = None

    def reset(self):
        obs, _ = self.env.reset(seed=self.first_seed)
        return obs

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        obs, rew, term, trunc, info = self.env.step(self._actions)
        done = term | trunc
        infos = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
        return obs, rew.astype(np.float32), done, infos

    def close(self):
        pass

    def get_attr(self, name, indices=None):
        return [getattr(self.env, name)] * self.num_envs

    def set_attr(self, name, value, indices=None):
        setattr(self.env, name, value)

    def env_method(self, name, *args, indices=None, **kwargs):
        return [getattr(self.env, name)(*args, **kwargs)] * self.num_envs

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * self.num_envs


def to_policy_file(model, template, out):
    """SB3's actor (Linear, ReLU, ..., Linear, Tanh) as an excavator-rl policy file, with the
    metadata (config, layout, action map) of `template`, a policy of the same config."""
    with safe_open(template, "pt") as f:
        meta = f.metadata()
    linears = [m for m in model.actor.mu if isinstance(m, torch.nn.Linear)]
    tensors = {}
    for l, layer in enumerate(linears):
        tensors[f"actor.{l}.weight"] = layer.weight.detach().float().contiguous()
        tensors[f"actor.{l}.bias"] = layer.bias.detach().float().contiguous()
    save_file(tensors, out, metadata=meta)


def mean_rmse(binary, model):
    out = subprocess.run([binary, "eval", "--model", model, "--traj", "all", "--format", "json"],
                         check=True, capture_output=True, text=True).stdout
    r = json.loads(out)["results"]
    task = lambda p: np.mean([x["rmse_cm"] for x in r if x["trajectory"].startswith(p)])
    return task("linear"), task("slope")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--bin", default="target/release/excavator-rl")
    args = ap.parse_args()
    torch.set_num_threads(1)
    tmp = tempfile.mkdtemp()

    t0 = time.perf_counter()
    subprocess.run([args.bin, "train", "--config", "td3_independent", "--seed", str(args.seed), "--quiet",
                    "--set", f"train.total_steps={args.steps}", "--out", f"{tmp}/ours"], check=True,
                   stdout=subprocess.DEVNULL)
    ours_s = time.perf_counter() - t0

    env = Sb3VecEnv(excavator_rl.VectorEnv(1, config="td3_independent"), args.seed)
    model = TD3("MlpPolicy", env, policy_kwargs=dict(net_arch=[64, 64]), batch_size=128, gamma=0.95,
                learning_starts=5_000, buffer_size=500_000, seed=args.seed, device="cpu",
                action_noise=NormalActionNoise(np.zeros(4), 0.3 * np.ones(4)))
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    sb3_s = time.perf_counter() - t0
    to_policy_file(model, f"{tmp}/ours/final.safetensors", f"{tmp}/sb3.safetensors")
    # the written file acts as SB3's actor does
    obs = np.random.default_rng(0).uniform(-1, 1, (8, env.observation_space.shape[0])).astype(np.float32)
    lines = "".join(json.dumps([float(v) for v in o]) + "\n" for o in obs)
    acted = subprocess.run([args.bin, "act", "--model", f"{tmp}/sb3.safetensors"], input=lines, text=True,
                           check=True, capture_output=True).stdout
    ours = np.array([json.loads(l) for l in acted.splitlines()])
    assert np.abs(ours - model.predict(obs, deterministic=True)[0]).max() < 1e-5, "export differs from SB3's actor"

    print("| learner | steps | wall s | linear rmse cm | slope rmse cm |")
    print("|---|---|---|---|---|")
    for name, path, wall in [("excavator-rl train", f"{tmp}/ours/final.safetensors", ours_s),
                             ("SB3 TD3 on VectorEnv", f"{tmp}/sb3.safetensors", sb3_s)]:
        lin, slo = mean_rmse(args.bin, path)
        print(f"| {name} | {args.steps} | {wall:.0f} | {lin:.2f} | {slo:.2f} |")


if __name__ == "__main__":
    main()
