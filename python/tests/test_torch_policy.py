"""The PyTorch policy and its ONNX export against the tool's own actor, on observations the
tool logged. Needs torch (and onnx, onnxruntime for the export); skipped without them.

    pip install pytest numpy torch safetensors onnx onnxscript onnxruntime
    cargo build --release && pytest python/tests/test_torch_policy.py
"""

import csv
import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from excavator_rl import torch as torch_policy  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]

BIN = os.environ.get("EXCAVATOR_RL_BIN", str(ROOT / "target" / "release" / "excavator-rl"))
MODELS = [
    "td3_independent", "td3_euclidean", "ddpg_independent", "td3_independent_randomized", "td3_independent_17",
    "td3_independent_adaptive",
]


def logged(model, tmp_path):
    """Every 5th step of `eval --log-obs` on slope_lv1: observations (n, obs_dim) and the
    actions the tool took on them (n, 4), as float32."""
    out = tmp_path / model
    path = ROOT / "models" / f"{model}.safetensors"
    subprocess.run([BIN, "eval", "--model", str(path), "--traj", "slope_lv1", "--out", str(out), "--log-obs"],
                   check=True, capture_output=True)
    with open(out / "slope_lv1.csv") as f:
        rows = list(csv.DictReader(f))[::5]
    obs_cols = sorted((c for c in rows[0] if c.startswith("obs_")), key=lambda c: int(c[4:]))
    obs = np.array([[float(r[c]) for c in obs_cols] for r in rows], np.float32)
    act = np.array([[float(r[f"action_{j}"]) for j in range(4)] for r in rows], np.float32)
    return obs, act


def act_cli(model, obs):
    """`excavator-rl act` on `obs`, one JSON line each."""
    lines = "".join(json.dumps([float(v) for v in o]) + "\n" for o in obs)
    path = ROOT / "models" / f"{model}.safetensors"
    done = subprocess.run([BIN, "act", "--model", str(path)], input=lines, text=True, check=True, capture_output=True)
    return np.array([json.loads(l) for l in done.stdout.splitlines()], np.float32)


@pytest.mark.parametrize("model", MODELS)
def test_torch_matches_the_tool(model, tmp_path):
    obs, taken = logged(model, tmp_path)
    policy, meta = torch_policy.load(ROOT / "models" / f"{model}.safetensors")
    assert policy.actor[0].in_features == int(meta["obs_dim"]) == obs.shape[1]
    with torch.no_grad():
        mine = policy(torch.from_numpy(obs)).numpy()
    # same f32 products summed in another order: a few ulps of the pre-activation
    np.testing.assert_allclose(mine, act_cli(model, obs), atol=2e-5, rtol=0)
    np.testing.assert_allclose(mine, taken, atol=2e-5, rtol=0)
    assert np.abs(taken).max() > 0.1, "the logged actions are not all near zero"


@pytest.mark.parametrize("model", [MODELS[0], MODELS[-1]])
def test_onnx_export_matches_torch(model, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    obs, _ = logged(model, tmp_path)
    policy, meta = torch_policy.load(ROOT / "models" / f"{model}.safetensors")
    out = str(tmp_path / "policy.onnx")
    torch_policy.export_onnx(policy, meta, out)
    session = ort.InferenceSession(out, providers=["CPUExecutionProvider"])
    got = session.run(["action"], {"obs": obs})[0]
    with torch.no_grad():
        want = policy(torch.from_numpy(obs)).numpy()
    np.testing.assert_allclose(got, want, atol=2e-5, rtol=0)
    props = session.get_modelmeta().custom_metadata_map
    assert json.loads(props["obs_layout"]) == json.loads(meta["obs_layout"])
