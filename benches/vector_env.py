"""Env-steps per second of `excavator_rl.VectorEnv` from Python, at several widths: random
actions drawn beforehand, autoreset included, median of REPS timings after a warm-up. Run
it pinned to one core to compare with `excavator-rl bench`'s env figure:

    pip install ./python
    taskset -c 0 python benches/vector_env.py --config td3_independent
"""

import argparse
import json
import statistics
import time

import numpy as np

import excavator_rl


def rate(n, config, steps, reps):
    env = excavator_rl.VectorEnv(n, config=config)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (16, n, 4)).astype(np.float32)
    rounds = max(steps // n, 1)

    def run():
        t = time.perf_counter()
        for k in range(rounds):
            env.step(actions[k % 16])
        return rounds * n / (time.perf_counter() - t)

    run()  # warm-up
    return statistics.median(run() for _ in range(reps))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="td3_independent")
    ap.add_argument("--widths", type=int, nargs="+", default=[1, 64, 1024])
    ap.add_argument("--steps", type=int, default=200_000, help="env-steps per timing")
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    for n in args.widths:
        r = rate(n, args.config, args.steps, args.reps)
        print(json.dumps({"num_envs": n, "config": args.config, "env_steps_per_s": round(r)}))


if __name__ == "__main__":
    main()
