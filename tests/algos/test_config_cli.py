"""Training configs: YAML files = defaults, unknown keys are one-line errors (exit 2), run folder contents."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import yaml

from tests.algos.conftest import cli
from visnav.algos import ALGORITHMS
from visnav.config import ConfigError, from_dict, replace, to_dict
from visnav.train import config_class, resolve_config

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.mark.parametrize("algo", list(ALGORITHMS))
def test_config_file_holds_the_defaults(algo):
    data = yaml.safe_load((CONFIGS / f"{algo.replace('-', '_')}.yaml").read_text())
    assert to_dict(resolve_config(algo, data)) == to_dict(config_class(algo)())


def test_paper_hyperparameters():
    ir = config_class("improved-reinforce")()
    assert (ir.learning_rate, ir.max_grad_norm, ir.gamma) == (5e-5, 10.0, 0.99)
    rf = config_class("reinforce")()
    assert (rf.learning_rate, rf.learning_rate_end, rf.max_iterations) == (1e-4, 1e-5, 100_000)
    comparison = resolve_config("reinforce", yaml.safe_load((CONFIGS / "reinforce_comparison.yaml").read_text()))
    assert (comparison.learning_rate, comparison.gamma) == (1e-3, 0.98)
    assert config_class("ppo")().clip_range == 0.2 and config_class("ppo")().learning_rate == 1.5e-4
    assert config_class("sac")().ent_coef == 0.15
    assert config_class("ddpg")().tau == 0.001
    dqn = config_class("dqn")()
    assert (dqn.target_update_interval, dqn.epsilon_decay, dqn.batch_size) == (1000, 0.995, 64)
    assert config_class("transformer-ppo")().encoder == "transformer"
    assert config_class("sac")(env_id="VisNav-Dense-v0").env_kwargs == {"action_mode": "continuous"}


def test_unknown_key_in_python_names_it():
    with pytest.raises(ConfigError, match="learning_rat'"):
        resolve_config("improved-reinforce", {"learning_rat": 1.0})


@dataclasses.dataclass
class _Inner:
    width: int = 1
    height: int = 2


@dataclasses.dataclass
class _Outer:
    inner: _Inner = dataclasses.field(default_factory=_Inner)
    seed: int = 0


def test_unknown_key_suggests_the_nearest_known_one():
    with pytest.raises(ConfigError, match=r"^unknown config key 'learning_rat' \(did you mean 'learning_rate'\?\)$"):
        resolve_config("improved-reinforce", {"learning_rat": 1.0})
    with pytest.raises(ConfigError, match=r"^unknown config key 'inner.widht' \(did you mean 'inner.width'\?\)$"):
        from_dict(_Outer, {"inner": {"widht": 3}})
    with pytest.raises(ConfigError, match=r"^unknown config key 'sed' \(did you mean 'seed'\?\)$"):
        replace(_Outer(), sed=1)
    # nothing close: the message lists what is known instead of guessing
    with pytest.raises(ConfigError, match=r"^unknown config key 'inner.colour' \(known: height, width\)$"):
        from_dict(_Outer, {"inner": {"colour": "red"}})


def test_unknown_key_in_config_file_is_one_line_exit_2(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("learning_rate: 1.0e-4\nn_stepz: 3\n")
    res = cli("train", "--algo", "improved-reinforce", "--out", str(tmp_path / "r"), "--config", str(path))
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "n_stepz" in res.stderr, res.stderr
    res = cli("train", "--algo", "dqn", "--out", str(tmp_path / "r"), "--set", "env_kwargs.widht=32", "--steps", "50")
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "widht" in res.stderr, res.stderr


def test_bad_values_and_envs_are_one_line(tmp_path):
    for extra in (["--env", "NoSuchEnv-v9"], ["--env", "no_such_module:Env-v0"], ["--steps", "0"],
                  ["--encoder", "nonsense", "--env", "VisNav-Straight-v0", "--steps", "10"]):
        res = cli("train", "--algo", "improved-reinforce", "--out", str(tmp_path / "r"), *extra)
        assert res.returncode == 2 and res.stderr.count("\n") == 1, (extra, res.stderr)


def test_run_folder_contents(tmp_path):
    out = tmp_path / "run"
    res = cli("train", "--algo", "improved-reinforce", "--env", "CartPole-v1", "--steps", "400", "--seed", "3",
              "--out", str(out), "--num-envs", "4", "--eval-every", "200", "--no-progress", "--json",
              "--set", "eval_episodes=2")
    assert res.returncode == 0, res.stderr
    saved = yaml.safe_load((out / "config.yaml").read_text())
    assert saved["algo"] == "improved-reinforce" and saved["seed"] == 3 and saved["num_envs"] == 4
    versions = json.loads((out / "versions.json").read_text())
    assert {"python", "torch", "gymnasium", "stable_baselines3", "numpy", "visnav", "git_commit"} <= set(versions)
    assert versions["seed"] == 3
    names = {line.split(",")[2] for line in (out / "metrics.csv").read_text().splitlines()[1:]}
    assert {"charts/SPS", "charts/episodic_return", "losses/value_loss", "losses/policy_loss",
            "eval/episodic_return"} <= names
    assert list((out / "tb").glob("events.out.tfevents.*"))
    assert json.loads(res.stdout.strip().splitlines()[-1])["step"] == 400
