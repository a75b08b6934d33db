"""Scenario source of ``VisNav-Suite-v0``: instances of the scenario suite (SPEC §3).

``gymnasium.make("VisNav-Suite-v0", split="test")`` draws uniformly from the 200 test
instances of the main suite; ``suite=`` picks a named suite (``sim | extreme | robustness |
urban``, ``train_test`` = ``sim``), one of its groups (``suite="robustness/gaussian_snr20"``) or a
single instance by id (``suite="sim-0042"``, then ``split`` is ignored). Each instance brings its
own weather and lighting (the env's ``weather=``/``lighting=`` kwargs do not apply to suite
instances); a group's ``env_kwargs`` (noise, robot speed) are *not* applied by the source — build
one env per group with them (:func:`suite_env_kwargs`), as the evaluator does.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from visnav.config import ConfigError
from visnav.envs.config import EnvConfig
from visnav.envs.scenario_source import WORLD_CACHE, Instance, conditions
from visnav.sim.suite import SuiteInstance, find_instance, select_instances, suite_rows

__all__ = ["SuiteSource", "render_instance_png", "suite_env_kwargs", "suite_rows"]


class SuiteSource:
    """Draws the instances of ``cfg.suite`` / ``cfg.split`` uniformly at random, or with
    ``cfg.curriculum`` > 0 partly in proportion to the failure rate of each instance's
    (layout, obstacle, lighting) combination (fed back by the env through :meth:`report`).

    Args:
        cfg: environment config; ``cfg.suite`` selects the instances (see the module docstring)
            and ``cfg.split`` the split.
        instances: explicit instance list instead of ``cfg.suite``/``cfg.split``.

    Raises:
        ConfigError: unknown suite, group or instance id, or an empty selection.
    """

    def __init__(self, cfg: EnvConfig, instances: Sequence[SuiteInstance] | None = None) -> None:
        self.cfg = cfg
        if instances is None:
            try:
                instances = select_instances(cfg.suite, cfg.split)
            except KeyError as e:
                raise ConfigError(f"suite: {e.args[0]}") from None
        self.instances: tuple[SuiteInstance, ...] = tuple(instances)
        if not self.instances:
            raise ConfigError(f"suite: {cfg.suite!r} has no {cfg.split!r} instances")
        combos = sorted({si.combination for si in self.instances})
        self.combinations: tuple[tuple[str, str, str], ...] = tuple(combos)
        combo_index = np.array([combos.index(si.combination) for si in self.instances])
        self._combo_of = {si.id: int(c) for si, c in zip(self.instances, combo_index, strict=True)}
        self._members = [np.flatnonzero(combo_index == c) for c in range(len(combos))]
        self.episodes = np.zeros(len(combos), dtype=np.int64)
        """Episodes reported per combination (of :attr:`combinations`)."""
        self.failures = np.zeros(len(combos), dtype=np.int64)
        """Failed episodes reported per combination."""

    def __len__(self) -> int:
        return len(self.instances)

    def instance(self, i: int) -> Instance:
        """The ``i``-th instance of the selection (deterministic iteration for evaluation)."""
        si = self.instances[i]
        spec = si.to_spec()
        world = WORLD_CACHE.get(spec)
        weather, lighting = conditions(si.weather, si.lighting)
        return Instance(spec, world, weather, lighting, instance_id=si.id)

    def failure_weights(self) -> np.ndarray:
        """(combinations,) draw probabilities of the prioritised draws: Laplace-smoothed failure rates,
        normalised (uniform over combinations before any report)."""
        rate = (self.failures + 1.0) / (self.episodes + 2.0)
        return rate / rate.sum()

    def draw(self, rng: np.random.Generator) -> Instance:
        """A drawn instance: uniform (one integer from ``rng``), or with ``cfg.curriculum`` > 0 a
        prioritised draw with that probability (see the class docstring)."""
        if self.cfg.curriculum > 0 and rng.random() < self.cfg.curriculum:
            members = self._members[int(rng.choice(len(self._members), p=self.failure_weights()))]
            return self.instance(int(members[rng.integers(len(members))]))
        return self.instance(int(rng.integers(len(self.instances))))

    def report(self, instance: Instance, success: bool) -> None:
        """Counts an episode's outcome for its instance's combination (instances from elsewhere are ignored)."""
        combo = self._combo_of.get(instance.instance_id)
        if combo is not None:
            self.episodes[combo] += 1
            self.failures[combo] += not success


def suite_env_kwargs(instance: SuiteInstance | str, **kwargs: Any) -> dict[str, Any]:
    """``gymnasium.make("VisNav-Suite-v0", **result)`` kwargs that run exactly this instance with
    its own ``env_kwargs`` (noise, robot speed), merged with ``kwargs`` (which win)."""
    si = find_instance(instance) if isinstance(instance, str) else instance
    return {**si.env_kwargs, "suite": si.id, "split": si.split, **kwargs}


def render_instance_png(instance_id: str, out_path: str | Path, width: int = 160, height: int = 120,
                        map_size: int = 512) -> Path:
    """Write a PNG of one suite instance: the first-person camera view at the start (with the
    instance's own noise, if any) beside the whole-world top-down map, and a caption with its
    parameters.

    Args:
        instance_id: suite id, e.g. ``sim-0042``.
        out_path: PNG file to write (parent folders are created).
        width: camera width in pixels.
        height: camera height in pixels.
        map_size: side of the top-down map in pixels.

    Returns:
        The path written.

    Raises:
        KeyError: unknown id.
    """
    import cv2

    from visnav.envs.nav_env import VisNavEnv, side_by_side

    si = find_instance(instance_id)
    env = VisNavEnv(layout="suite", render_mode="rgb_array", **suite_env_kwargs(si, width=width, height=height))
    try:
        env.reset(seed=0)
        image = side_by_side(env.camera_image(), env.map_image(size=map_size, window=None))
        route = env.instance.world.route_length if env.instance is not None else si.route_length
    finally:
        env.close()
    lines = [
        f"{si.id}  {si.suite}/{si.group}  split={si.split}  layout={si.layout}  obstacles={si.obstacle_type}",
        f"lighting={si.lighting}  weather={si.weather}  n_dynamic={si.n_dynamic}  seed={si.seed}  "
        f"route={route:.1f} m",
    ]
    if si.env_kwargs:
        lines.append(f"env_kwargs={si.env_kwargs}")
    line_h = 22
    caption = np.zeros((line_h * len(lines) + 8, image.shape[1], 3), dtype=np.uint8)
    for k, text in enumerate(lines):
        cv2.putText(caption, text, (6, line_h * (k + 1)), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                    cv2.LINE_AA)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), cv2.cvtColor(np.concatenate([image, caption], axis=0), cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {out}")
    return out
