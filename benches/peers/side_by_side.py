"""Side by side on this machine: TD3 updates/s at batch 256 of `excavator-rl bench` and of
Stable-Baselines3 (PyTorch) and SBX (JAX), with the same nets (actor 17-180-180-180-4, two
critics 21-180-180-180-1; configs/bench_peers.toml), on one thread (`taskset -c 0`) and two
(`taskset -c 0,1`), in ROUNDS interleaved rounds, so that all of them see the same state of a
machine whose speed changes within minutes; last in each round, excavator-rl with Table I's
nets (critic 2 64-180-180). Prints a Markdown table:
medians (range) of the rounds and the median of the per-round ratios.

    pip install -r benches/peers/requirements.txt    # in a virtual environment
    cargo build --release
    python benches/peers/side_by_side.py --rounds 5 --bin target/release/excavator-rl
"""

import argparse
import json
import os
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
# "table1": excavator-rl with Table I's nets (critic 2 64-180-180)
LIBS = ["ours", "sb3", "sbx", "table1"]


def run(lib, threads, binary):
    """One figure of `lib` on `threads` threads (pinned to that many CPUs), updates/s."""
    if lib in ("ours", "table1"):
        cmd = [binary, "bench", "--format", "json", "--threads", str(threads)]
        if lib == "ours":
            cmd += ["--config", os.path.join(HERE, "..", "..", "configs", "bench_peers.toml")]
        rate = lambda out: json.loads(out)["td3_updates_per_s_b256"]
    else:
        cmd = [sys.executable, os.path.join(HERE, "td3_update.py"), "--lib", lib, "--threads", str(threads)]
        # its JSON line comes last, after whatever the libraries print
        rate = lambda out: json.loads(out.strip().splitlines()[-1])["updates_per_s"]
    cpus = "0" if threads == 1 else "0,1"
    return rate(subprocess.run(["taskset", "-c", cpus] + cmd, check=True, capture_output=True, text=True).stdout)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--bin", default="target/release/excavator-rl")
    args = ap.parse_args()
    rates = {(lib, t): [] for lib in LIBS for t in (1, 2)}
    for r in range(args.rounds):
        for t in (1, 2):
            for lib in LIBS:
                rates[(lib, t)].append(run(lib, t, args.bin))
                print(f"round {r + 1} threads {t} {lib}: {rates[(lib, t)][-1]:.1f} updates/s", file=sys.stderr)

    def fmt(xs):
        return f"{statistics.median(xs):.0f} ({min(xs):.0f}-{max(xs):.0f})"

    print("| threads | excavator-rl | Stable-Baselines3 | SBX | ours / SB3 | ours / SBX | excavator-rl, Table I nets |")
    print("|---|---|---|---|---|---|---|")
    for t in (1, 2):
        ours = rates[("ours", t)]
        ratio = {lib: [o / x for o, x in zip(ours, rates[(lib, t)])] for lib in ("sb3", "sbx")}
        print(f"| {t} | {fmt(ours)} | {fmt(rates[('sb3', t)])} | {fmt(rates[('sbx', t)])} | "
              f"{statistics.median(ratio['sb3']):.2f}x | {statistics.median(ratio['sbx']):.2f}x | "
              f"{fmt(rates[('table1', t)])} |")


if __name__ == "__main__":
    main()
