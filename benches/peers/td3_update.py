"""TD3 gradient updates per second of Stable-Baselines3 (PyTorch) and SBX (JAX), with the
shapes of excavator-rl: `--shape table1` as `bench --config configs/bench_peers.toml`
(17 observations, actor and both critics 3 x 180 hidden, batch 256), `--shape recommended`
as `bench --config configs/bench_peers_recommended.toml` (58 observations, 2 x 64, batch
128, plain TD3); 4 actions, policy delay 2.

Each figure: the median of REPS timings of UPDATES updates (`model.train`, which samples the
replay buffer, updates the critics, and the actor and the targets every 2nd update), after a
warm-up (and, for SBX, the jit compilation). Threads: run under `taskset -c 0` (one) or
`taskset -c 0,1` (two); torch is told the same number. Prints one JSON object.

    python benches/peers/td3_update.py --lib sb3 --threads 1
"""

import argparse
import json
import os
import statistics
import time

import gymnasium as gym
import numpy as np

ACT_DIM = 4
# observation width, hidden layers, batch
SHAPES = {"table1": (17, [180, 180, 180], 256), "recommended": (58, [64, 64], 128)}


class ShapeEnv(gym.Env):
    """Random transitions with the excavator's observation and action widths: only the
    replay buffer's contents come from it, and the update's cost does not depend on them."""

    def __init__(self, obs_dim):
        self.obs_dim = obs_dim
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self.np_random.uniform(-1, 1, self.obs_dim).astype(np.float32), {}

    def step(self, action):
        self.t += 1
        obs = self.np_random.uniform(-1, 1, self.obs_dim).astype(np.float32)
        return obs, float(-np.square(action).sum()), False, self.t >= 200, {}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--lib", choices=["sb3", "sbx"], required=True)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--shape", choices=sorted(SHAPES), default="table1")
    ap.add_argument("--batch", type=int, help="default: the shape's")
    ap.add_argument("--updates", type=int, default=100)
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    obs_dim, hidden, batch = SHAPES[args.shape]
    args.batch = args.batch or batch
    if args.lib == "sb3":
        import torch
        from stable_baselines3 import TD3

        torch.set_num_threads(args.threads)
        torch.set_num_interop_threads(1)
        version = "torch " + torch.__version__
    else:
        import jax
        from sbx import TD3

        version = "jax " + jax.__version__
    env = ShapeEnv(obs_dim)
    model = TD3(
        "MlpPolicy",
        env,
        policy_kwargs=dict(net_arch=hidden),
        batch_size=args.batch,
        learning_starts=10**9,  # learn() below only fills the buffer
        buffer_size=100_000,
        policy_delay=2,
        seed=0,
        device="cpu",
    )
    model.learn(total_timesteps=5_000)  # fills the buffer and sets up the logger
    model.train(gradient_steps=args.updates, batch_size=args.batch)  # warm-up (and jit)
    times = []
    for _ in range(args.reps):
        t0 = time.perf_counter()
        model.train(gradient_steps=args.updates, batch_size=args.batch)
        times.append((time.perf_counter() - t0) / args.updates)
    ms = 1e3 * statistics.median(times)
    print(json.dumps({
        "lib": args.lib, "shape": args.shape, "version": version, "threads": args.threads, "cpus": len(os.sched_getaffinity(0)),
        "batch": args.batch, "ms_per_update": ms, "updates_per_s": 1e3 / ms,
        "ms_range": [1e3 * min(times), 1e3 * max(times)],
    }))


if __name__ == "__main__":
    main()
