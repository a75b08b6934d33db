"""ONNX export + ONNX Runtime parity with PyTorch."""

from __future__ import annotations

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
