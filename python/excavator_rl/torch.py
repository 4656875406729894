"""An excavator-rl policy file in PyTorch, and its export to ONNX.

    pip install torch safetensors onnx onnxscript     # the last two only for --onnx
    python -m excavator_rl.torch models/td3_independent.safetensors --onnx policy.onnx

As a module: `policy, meta = excavator_rl.torch.load("models/td3_independent.safetensors")`, then
`policy(obs)` with `obs` of shape (batch, obs_dim), laid out as `meta["obs_layout"]`, gives
the actions (batch, 4) in [-1, 1] (swing, boom, arm, bucket): what `excavator-rl act` prints
(a residual policy's correction added to the observation's `reference_action`).
"""

import argparse
import json
import re

import torch
from safetensors import safe_open

LAYER = re.compile(r"^actor\.(\d+)\.(weight|bias)$")


class Policy(torch.nn.Module):
    """The actor: linear layers, ReLU between them, tanh on the output. Its parameter names are
    the file's (`actor.{l}.weight` (n_out, n_in), `actor.{l}.bias`), so `load_state_dict`
    takes the file's tensors as they are. `residual` = (offset of `reference_action` in the
    observation, rho): the action is clamp(a_ref + rho * actor(obs), -1, 1) (`env.residual`)."""

    def __init__(self, sizes, residual=None):
        super().__init__()
        self.actor = torch.nn.ModuleList(torch.nn.Linear(a, b) for a, b in zip(sizes, sizes[1:]))
        self.residual = residual

    def forward(self, obs):  # (batch, obs_dim) -> (batch, act_dim)
        x = obs
        for layer in self.actor[:-1]:
            x = torch.relu(layer(x))
        a = torch.tanh(self.actor[-1](x))
        if self.residual is not None:
            at, rho = self.residual
            a = torch.clamp(obs[:, at : at + a.shape[1]] + rho * a, -1.0, 1.0)
        return a


def residual_of(meta):
    """(offset of `reference_action` in the observation, rho) of a residual policy's
    metadata (its `residual` entry), else None."""
    if "residual" not in meta:
        return None
    r = json.loads(meta["residual"])
    return int(r["reference_action_offset"]), float(r["scale"])


def load(path):
    """The policy of a policy file or of a training checkpoint (its online actor), in eval
    mode, and the file's metadata (a dict of strings)."""
    with safe_open(path, "pt") as f:
        meta = f.metadata() or {}
        state = {k: f.get_tensor(k) for k in f.keys() if LAYER.match(k)}
    for key, want in (("hidden_activation", "relu"), ("output_activation", "tanh")):
        if meta.get(key) != want:
            raise ValueError(f"{path}: metadata `{key}` is {meta.get(key)!r}, expected {want!r}")
    layers = 1 + max(int(LAYER.match(k).group(1)) for k in state)
    sizes = [state["actor.0.weight"].shape[1]] + [state[f"actor.{l}.weight"].shape[0] for l in range(layers)]
    policy = Policy(sizes, residual_of(meta))
    policy.load_state_dict(state)  # strict: every layer's weight and bias, nothing else
    return policy.eval(), meta


def export_onnx(policy, meta, out):
    """Write `policy` as an ONNX graph with input `obs` (batch, obs_dim) and output `action`
    (batch, act_dim); the policy file's metadata goes along as the model's metadata_props."""
    import onnx

    obs_dim = policy.actor[0].in_features
    torch.onnx.export(
        policy,
        (torch.zeros(1, obs_dim),),
        out,
        input_names=["obs"],
        output_names=["action"],
        dynamic_shapes={"obs": {0: torch.export.Dim("batch")}},
        dynamo=True,  # torch.export, the exporter of torch >= 2.9 (needs onnxscript)
    )
    model = onnx.load(out)
    for key in ("format", "obs_dim", "act_dim", "obs_layout", "action", "residual"):
        if key in meta:
            model.metadata_props.add(key=key, value=meta[key])
    onnx.checker.check_model(model)
    onnx.save(model, out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", help="a policy file (.safetensors) or a training checkpoint")
    ap.add_argument("--onnx", metavar="OUT", help="write the policy as ONNX here")
    args = ap.parse_args()
    policy, meta = load(args.model)
    layout = json.loads(meta.get("obs_layout", "[]"))
    sizes = [policy.actor[0].in_features] + [l.out_features for l in policy.actor]
    print(f"{args.model}: layers {sizes}; observation " + ", ".join(f"{e['name']}[{e['width']}]" for e in layout))
    if args.onnx:
        export_onnx(policy, meta, args.onnx)
        print(f"wrote {args.onnx}")


if __name__ == "__main__":
    main()
