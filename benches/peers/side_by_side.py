"""Side by side on this machine: TD3 updates/s of `excavator-rl bench` and of
Stable-Baselines3 (PyTorch), SBX (JAX) and RLtools (C++, OpenBLAS), with the same nets and
batch, for two shapes:
- table1: actor 17-180-180-180-4, two critics 21-180-180-180-1, batch 256
  (configs/bench_peers.toml); with it, excavator-rl with Table I's nets (critic 2 64-180-180);
- recommended: actor 58-64-64-4, critics 62-64-64, batch 128 (configs/bench_peers_recommended.toml:
  plain TD3, as the peers run it); with it, excavator-rl's preset configs/td3_independent.toml,
  whose update also carries its recipe (3-step targets, the CAPS term, an averaged actor);
on one thread (`taskset -c 0`) and two (`taskset -c 0,1`), in ROUNDS interleaved rounds, so
that all of them see the same state of a machine whose speed changes within minutes. Prints
a Markdown table: medians (range) of the rounds and the median of the per-round ratios.

    pip install -r benches/peers/requirements.txt    # in a virtual environment
    apt-get install g++ libopenblas-dev                # RLtools' build and BLAS backend
    cargo build --release
    python benches/peers/side_by_side.py --rounds 5 --bin target/release/excavator-rl

RLtools' figure is `rltools_td3.cpp` (its TD3 loop core's `step` on an environment that
costs nothing), built here per shape with g++ -O3 -march=native against the headers of the
`rltools` package; OpenBLAS gets as many threads as the others (OPENBLAS_NUM_THREADS).
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
# "own": excavator-rl's own preset at the shape, Table I's nets (critic 2 64-180-180) for
# table1, the recipe of configs/td3_independent.toml for recommended
LIBS = {s: ["ours", "sb3", "sbx", "rltools", "own"] for s in ("table1", "recommended")}
# excavator-rl's config per (entry, shape); none: `bench`'s default config, Table I's nets
OUR_CONFIGS = {("ours", "table1"): "bench_peers.toml", ("ours", "recommended"): "bench_peers_recommended.toml",
               ("own", "recommended"): "td3_independent.toml"}
CONFIGS = os.path.join(HERE, "..", "..", "configs")
# RLtools' build per shape: observation width, hidden width, layers (its count includes the
# output layer), batch
RLTOOLS_SHAPES = {"table1": (17, 180, 4, 256), "recommended": (58, 64, 3, 128)}


def build_rltools(shape, out_dir):
    """`rltools_td3.cpp` compiled for `shape`; the path of the binary."""
    import rltools

    include = os.path.join(os.path.dirname(rltools.__file__), "external", "rl_tools", "include")
    obs, hidden, layers, batch = RLTOOLS_SHAPES[shape]
    exe = os.path.join(out_dir, f"rltools_td3_{shape}")
    subprocess.run(["g++", "-std=c++17", "-O3", "-march=native", f"-I{include}", "-DRL_TOOLS_BACKEND_ENABLE_OPENBLAS",
                    "-DRL_TOOLS_DISABLE_UNALIGNED_MEMORY_ALLOCATIONS", f"-DEXRL_OBS_DIM={obs}", f"-DEXRL_HIDDEN={hidden}",
                    f"-DEXRL_NUM_LAYERS={layers}", f"-DEXRL_BATCH={batch}", os.path.join(HERE, "rltools_td3.cpp"),
                    "-o", exe, "-lopenblas"], check=True)
    return exe


def run(lib, shape, threads, binary, rltools_exe):
    """One figure of `lib` for `shape` on `threads` threads (pinned to that many CPUs), updates/s."""
    env = None
    if lib == "rltools":
        steps = "300" if shape == "table1" else "2000"
        cmd = [rltools_exe[shape], steps, "5"]
        env = {**os.environ, "OPENBLAS_NUM_THREADS": str(threads)}
        rate = lambda out: json.loads([l for l in out.splitlines() if l.startswith("{")][-1])["updates_per_s"]
    elif lib in ("ours", "own"):
        cmd = [binary, "bench", "--format", "json", "--threads", str(threads)]
        config = OUR_CONFIGS.get((lib, shape))
        if config:
            cmd += ["--config", os.path.join(CONFIGS, config), "--loop-steps", "0"]
        key = "td3_updates_per_s_b256" if shape == "table1" else "updates_per_s_config_batch"
        rate = lambda out: json.loads(out)[key]
    else:
        cmd = [sys.executable, os.path.join(HERE, "td3_update.py"), "--lib", lib, "--shape", shape,
               "--threads", str(threads)]
        # its JSON line comes last, after whatever the libraries print
        rate = lambda out: json.loads(out.strip().splitlines()[-1])["updates_per_s"]
    cpus = "0" if threads == 1 else "0,1"
    return rate(subprocess.run(["taskset", "-c", cpus] + cmd, check=True, capture_output=True, text=True, env=env).stdout)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--bin", default="target/release/excavator-rl")
    ap.add_argument("--shapes", nargs="+", choices=sorted(LIBS), default=["table1", "recommended"])
    args = ap.parse_args()
    build_dir = tempfile.mkdtemp(prefix="rltools-")
    rltools_exe = {s: build_rltools(s, build_dir) for s in args.shapes}
    rates = {(lib, s, t): [] for s in args.shapes for lib in LIBS[s] for t in (1, 2)}
    for r in range(args.rounds):
        for s in args.shapes:
            for t in (1, 2):
                for lib in LIBS[s]:
                    rates[(lib, s, t)].append(run(lib, s, t, args.bin, rltools_exe))
                    print(f"round {r + 1} {s} threads {t} {lib}: {rates[(lib, s, t)][-1]:.1f} updates/s",
                          file=sys.stderr)

    def fmt(xs):
        return f"{statistics.median(xs):.0f} ({min(xs):.0f}-{max(xs):.0f})" if xs else "-"

    peers = ("sb3", "sbx", "rltools")
    print("| shape | threads | excavator-rl | Stable-Baselines3 | SBX | RLtools | ours / SB3 | ours / SBX | ours / RLtools "
          "| excavator-rl, own preset |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for s in args.shapes:
        for t in (1, 2):
            ours = rates[("ours", s, t)]
            ratio = {lib: statistics.median(o / x for o, x in zip(ours, rates[(lib, s, t)])) for lib in peers}
            print(f"| {s} | {t} | {fmt(ours)} | " + " | ".join(fmt(rates[(lib, s, t)]) for lib in peers) + " | "
                  + " | ".join(f"{ratio[lib]:.2f}x" for lib in peers) + f" | {fmt(rates[('own', s, t)])} |")


if __name__ == "__main__":
    main()
