"""The CLI as the tests drive it: the binary, the observations and actions `eval --log-obs`
logs, and `act`."""

import csv
import json
import os
import pathlib
import subprocess

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = os.environ.get("EXCAVATOR_RL_BIN", str(ROOT / "target" / "release" / "excavator-rl"))


def logged(model, tmp_path, every):
    """Every `every`-th step of `eval --model MODEL --log-obs` on slope_lv1: observations
    (n, obs_dim) and the actions the tool took on them (n, 4), as float32."""
    out = tmp_path / pathlib.Path(model).stem
    subprocess.run([BIN, "eval", "--model", str(model), "--traj", "slope_lv1", "--out", str(out), "--log-obs"],
                   check=True, capture_output=True)
    with open(out / "slope_lv1.csv") as f:
        rows = list(csv.DictReader(f))[::every]
    obs_cols = sorted((c for c in rows[0] if c.startswith("obs_")), key=lambda c: int(c[4:]))
    obs = np.array([[float(r[c]) for c in obs_cols] for r in rows], np.float32)
    act = np.array([[float(r[f"action_{j}"]) for j in range(4)] for r in rows], np.float32)
    return obs, act


def act_cli(model, obs):
    """`excavator-rl act --model MODEL` on `obs`, one JSON line each, as float32 (n, 4)."""
    lines = "".join(json.dumps([float(v) for v in o]) + "\n" for o in obs)
    done = subprocess.run([BIN, "act", "--model", str(model)], input=lines, text=True, check=True,
                          capture_output=True)
    return np.array([json.loads(l) for l in done.stdout.splitlines()], np.float32)
