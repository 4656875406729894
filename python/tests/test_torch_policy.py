"""The PyTorch policy and its ONNX export against the tool's own actor, on observations the
tool logged. Needs torch (and onnx, onnxruntime for the export); skipped without them.

    pip install pytest numpy torch safetensors onnx onnxscript onnxruntime
    cargo build --release && pytest python/tests/test_torch_policy.py
"""

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from excavator_rl import torch as torch_policy  # noqa: E402

from _cli import ROOT, act_cli, logged  # noqa: E402

MODELS = [
    "td3_independent", "td3_euclidean", "ddpg_independent", "td3_independent_randomized", "td3_independent_17",
    "td3_independent_adaptive",
]


@pytest.mark.parametrize("model", MODELS)
def test_torch_matches_the_tool(model, tmp_path):
    path = ROOT / "models" / f"{model}.safetensors"
    obs, taken = logged(path, tmp_path, every=5)
    policy, meta = torch_policy.load(path)
    assert policy.actor[0].in_features == int(meta["obs_dim"]) == obs.shape[1]
    with torch.no_grad():
        mine = policy(torch.from_numpy(obs)).numpy()
    # same f32 products summed in another order: a few ulps of the pre-activation
    np.testing.assert_allclose(mine, act_cli(path, obs), atol=2e-5, rtol=0)
    np.testing.assert_allclose(mine, taken, atol=2e-5, rtol=0)
    assert np.abs(taken).max() > 0.1, "the logged actions are not all near zero"


@pytest.mark.parametrize("model", [MODELS[0], MODELS[-1]])
def test_onnx_export_matches_torch(model, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    path = ROOT / "models" / f"{model}.safetensors"
    obs, _ = logged(path, tmp_path, every=5)
    policy, meta = torch_policy.load(path)
    out = str(tmp_path / "policy.onnx")
    torch_policy.export_onnx(policy, meta, out)
    session = ort.InferenceSession(out, providers=["CPUExecutionProvider"])
    got = session.run(["action"], {"obs": obs})[0]
    with torch.no_grad():
        want = policy(torch.from_numpy(obs)).numpy()
    np.testing.assert_allclose(got, want, atol=2e-5, rtol=0)
    props = session.get_modelmeta().custom_metadata_map
    assert json.loads(props["obs_layout"]) == json.loads(meta["obs_layout"])
