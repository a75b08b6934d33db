"""ONNX export + ONNX Runtime parity with PyTorch."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
import torch
from gymnasium import spaces

from visnav.deploy import OnnxPolicy, export_onnx
from visnav.models import build_policy, visnav_observation_space
from visnav.models.pruning import prune_policy


def fresh_inputs(height: int, width: int, batch: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "rgb": rng.random((batch, 3, height, width), dtype=np.float32),
        "depth": rng.random((batch, 1, height, width), dtype=np.float32),
        "state": rng.standard_normal((batch, 8), dtype=np.float32),
    }


def check_parity(policy, onnx_policy, height, width, batch, seed):
    obs = fresh_inputs(height, width, batch, seed)
    with torch.no_grad():
        t_logits, t_value = policy({k: torch.from_numpy(v) for k, v in obs.items()})
    o_logits, o_value = onnx_policy(obs)
    assert o_logits.shape == (batch, 6) and o_value.shape == (batch,)
    assert np.abs(o_logits - t_logits.numpy()).max() < 1e-4
    assert np.abs(o_value - t_value.numpy()).max() < 1e-4
    np.testing.assert_array_equal(o_logits.argmax(-1), t_logits.numpy().argmax(-1))


@pytest.mark.parametrize(
    "encoder, prune, hw",
    [("res_attn_lite", 0.5, (64, 64)), ("paper_cnn", 0.0, (120, 160)), ("transformer", 0.0, (64, 64))],
)
def test_onnx_runtime_matches_torch(tmp_path, encoder, prune, hw):
    torch.manual_seed(0)
    policy = build_policy(visnav_observation_space(*hw), spaces.Discrete(6), encoder=encoder).eval()
    prune_policy(policy, prune)
    path = export_onnx(policy, tmp_path / "policy.onnx")
    onnx_policy = OnnxPolicy(path, intra_op_threads=1)
    assert onnx_policy.input_names == ["rgb", "depth", "state"]
    assert onnx_policy.output_names == ["logits", "value"]
    check_parity(policy, onnx_policy, *hw, batch=1, seed=11)  # fresh inputs, not the export ones
    check_parity(policy, onnx_policy, *hw, batch=3, seed=12)  # dynamic batch


def test_unbatched_observation_and_act(tmp_path):
    torch.manual_seed(1)
    policy = build_policy(visnav_observation_space(), spaces.Discrete(6), encoder="paper_cnn").eval()
    onnx_policy = OnnxPolicy(export_onnx(policy, tmp_path / "p.onnx", dynamic_batch=False))
    obs = {k: v[0] for k, v in fresh_inputs(64, 64, 1, 3).items()}
    action = onnx_policy.act(obs)
    with torch.no_grad():
        expected = policy({k: torch.from_numpy(v[None]) for k, v in obs.items()})[0].argmax(-1).numpy()
    np.testing.assert_array_equal(action, expected)


def test_onnx_agent_acts_on_raw_observations(tmp_path):
    from visnav.deploy import OnnxAgent
    from visnav.perception import PerceptionPipeline, PreprocessConfig
    from visnav.sim.camera import CameraConfig

    torch.manual_seed(2)
    policy = build_policy(visnav_observation_space(), spaces.Discrete(6), encoder="paper_cnn").eval()
    pipeline = PerceptionPipeline(PreprocessConfig(), CameraConfig(k1=-0.1))
    agent = OnnxAgent(export_onnx(policy, tmp_path / "p.onnx"), pipeline)
    rng = np.random.default_rng(0)
    raw = {
        "rgb": rng.integers(0, 256, (3, 64, 64), dtype=np.uint8),
        "depth": rng.integers(0, 256, (1, 64, 64), dtype=np.uint8),
        "state": rng.standard_normal(8).astype(np.float32),
    }
    agent.reset()
    action = agent.act(raw)
    processed = PerceptionPipeline(PreprocessConfig(), CameraConfig(k1=-0.1))(raw)
    with torch.no_grad():
        expected = policy({k: torch.from_numpy(np.asarray(v)[None]) for k, v in processed.items()})[0].argmax(-1)
    assert action == int(expected)
    assert 0 <= agent.act(raw, deterministic=False, rng=rng) < 6
    # the interpolation rule hands on the policy's probabilities as the interpolation mode's scores
    from visnav.envs.decision import SCORE_TEMPERATURE, DecisionRule

    blended = OnnxAgent(tmp_path / "p.onnx", pipeline, decision=DecisionRule("interpolation"))
    blended.reset()
    scores = blended.act(raw)
    with torch.no_grad():
        probs = torch.softmax(policy({k: torch.from_numpy(np.asarray(v)[None]) for k, v in processed.items()})[0], -1)
    assert scores.shape == (6,) and scores.dtype == np.float32
    np.testing.assert_allclose(np.exp(SCORE_TEMPERATURE * scores.astype(np.float64)), probs[0].numpy(), rtol=1e-4)


def _float_weights(model) -> dict[str, np.ndarray]:
    import onnx
    from onnx import numpy_helper

    return {t.name: numpy_helper.to_array(t) for t in model.graph.initializer
            if t.data_type in (onnx.TensorProto.FLOAT, onnx.TensorProto.FLOAT16)}


def _outputs(policy, obs):
    with torch.no_grad():
        logits, value = policy({k: torch.from_numpy(v) for k, v in obs.items()})
    return logits.numpy(), value.numpy()


def test_fp16_weights_halve_the_file_and_compute_in_float32(tmp_path):
    import onnx

    torch.manual_seed(3)
    policy = build_policy(visnav_observation_space(), spaces.Discrete(6), encoder="paper_cnn").eval()
    full = export_onnx(policy, tmp_path / "fp32.onnx", weights="fp32")
    half = export_onnx(policy, tmp_path / "fp16.onnx", weights="fp16")
    assert half.stat().st_size < 0.52 * full.stat().st_size
    model = onnx.load(str(half))
    weights = _float_weights(model)
    stored_half = {k for k, v in weights.items() if v.dtype == np.float16}
    # every weight tensor is float16; only scalars (and the one-element critic bias) stay float32
    assert all(v.size <= 1 for k, v in weights.items() if k not in stored_half)
    # each is the fp32 export's tensor, rounded
    originals = {k: v for k, v in _float_weights(onnx.load(str(full))).items() if v.size > 1}
    assert stored_half == {f"{k}_fp16" for k in originals}
    for name, array in originals.items():
        np.testing.assert_array_equal(weights[f"{name}_fp16"], array.astype(np.float16))
    casts = [n for n in model.graph.node if n.op_type == "Cast"]
    assert sorted(n.input[0] for n in casts) == sorted(stored_half)
    assert all(n.attribute[0].i == onnx.TensorProto.FLOAT for n in casts)
    obs = fresh_inputs(64, 64, batch=32, seed=21)
    t_logits, t_value = _outputs(policy, obs)
    logits, value = OnnxPolicy(half)(obs)
    assert logits.dtype == np.float32 and value.dtype == np.float32
    # weights rounded to 11 significant bits: errors of ~1e-3 (measured 1.4e-3 on the logits), not 1e-6
    assert np.abs(logits - t_logits).max() < 1e-2 and np.abs(value - t_value).max() < 1e-2
    np.testing.assert_array_equal(logits.argmax(-1), t_logits.argmax(-1))


def test_int8_export_quantises_every_conv_and_linear_layer(tmp_path):
    import onnx

    torch.manual_seed(4)
    policy = build_policy(visnav_observation_space(), spaces.Discrete(6), encoder="paper_cnn").eval()
    full = export_onnx(policy, tmp_path / "fp32.onnx", weights="fp32")
    small = export_onnx(policy, tmp_path / "int8.onnx", weights="int8")
    assert not (tmp_path / "int8.fp32.tmp.onnx").exists()
    assert small.stat().st_size < 0.3 * full.stat().st_size
    model = onnx.load(str(small))
    ops = [n.op_type for n in model.graph.node]
    assert ops.count("ConvInteger") == 3 and ops.count("MatMulInteger") == 7
    assert "Conv" not in ops and "Gemm" not in ops
    # what stays floating point: biases, scales and the arithmetic's constants, no weight matrix
    assert max(v.size for v in _float_weights(model).values()) <= 256
    obs = fresh_inputs(64, 64, batch=32, seed=22)
    t_logits, t_value = _outputs(policy, obs)
    logits, value = OnnxPolicy(small)(obs)
    # 8-bit weights and activations: logit errors of a few percent of their spread (measured 0.08)
    assert np.abs(logits - t_logits).max() < 0.25 and np.abs(value - t_value).max() < 0.25
    assert np.abs(logits - t_logits).max() > 1e-3  # it is quantised, not the fp32 graph again


def test_export_drops_the_exporters_debug_metadata(tmp_path):
    import onnx

    torch.manual_seed(5)
    policy = build_policy(visnav_observation_space(), spaces.Discrete(6), encoder="paper_cnn").eval()
    path = export_onnx(policy, tmp_path / "p.onnx", weights="fp32")
    assert all(len(n.metadata_props) == 0 for n in onnx.load(str(path)).graph.node)
    data = path.read_bytes()
    assert b"stack_trace" not in data and b"visnav/models" not in data


def test_export_rejects_an_unknown_weight_format(tmp_path):
    policy = build_policy(visnav_observation_space(), spaces.Discrete(6), encoder="paper_cnn").eval()
    with pytest.raises(ValueError, match="weights='bf16'"):
        export_onnx(policy, tmp_path / "p.onnx", weights="bf16")
    assert not (tmp_path / "p.onnx").exists()


def test_export_cli_offers_every_weight_format_with_the_documented_default():
    from visnav.cli import build_parser
    from visnav.deploy.onnx_export import DEFAULT_WEIGHTS, WEIGHT_FORMATS

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    option = next(a for a in sub.choices["export"]._actions if a.dest == "weights")
    assert tuple(option.choices) == WEIGHT_FORMATS and option.default == DEFAULT_WEIGHTS
    args = parser.parse_args(["export", "--pretrained", "--out", "p.onnx"])
    assert args.weights == DEFAULT_WEIGHTS == "int8"


def test_default_export_of_the_pretrained_policy_is_small_and_acts_like_it(tmp_path, capsys):
    import gymnasium as gym

    import visnav
    from visnav.cli import main
    from visnav.eval.runner import EVAL_SEED

    out = tmp_path / "pretrained.onnx"
    assert main(["export", "--pretrained", "--out", str(out)]) == 0
    assert "int8 weights" in capsys.readouterr().out
    assert out.stat().st_size <= 1_000_000  # the deployable-model claim (0.30 MB measured)
    agent = visnav.load_agent("pretrained")
    # real observations: the first 10 sim test scenarios (evaluation seeds) as the PyTorch policy drives them
    env = gym.make("VisNav-Suite-v0", split="test", **agent.env_kwargs)
    seen = []
    for k in range(10):
        obs, _ = env.reset(seed=EVAL_SEED + k)
        for _ in range(60):
            seen.append(obs)
            obs, _, terminated, truncated, _ = env.step(agent.act(obs))
            if terminated or truncated:
                break
    env.close()
    batch = {key: np.stack([o[key] for o in seen]) for key in seen[0]}
    with torch.no_grad():
        t_logits, t_value = agent.policy({k: torch.from_numpy(v) for k, v in batch.items()})
    logits, value = OnnxPolicy(out)({k: v.astype(np.float32) for k, v in batch.items()})
    assert len(seen) >= 500
    # measured 99.5 % on these 600 observations (96.7 % on 1,903 from 20 scenarios × 100 steps)
    assert (logits.argmax(-1) == t_logits.numpy().argmax(-1)).mean() >= 0.97
    # values of ~130 reward units; measured max error 2.8
    assert np.abs(value - t_value.numpy() * agent.value_scale).max() < 6.0
