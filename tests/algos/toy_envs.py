"""Third-party-style toy envs for the generality tests (imported via ``tests.algos.toy_envs:ID``).

``ToyImage-v0``: a channels-last uint8 RGB image with one lit quadrant; the right action is its index (4).
``ToyDict-v0``: a Dict of a grey image and a 3-vector; the right action is ``vec[0] > 0``.
``ToyKinds-v0``: one observation kind per ``kind`` (:data:`KINDS`: the Box shapes third-party envs
give), the answer (0 or 1) shown in it; ``continuous=True`` takes a Box action whose sign is the answer.
All: +1 per right action, 8 steps per episode (truncation), ``is_success`` when all were right.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class _Toy(gym.Env):
    length = 8
    n_answers = 2

    def __init__(self) -> None:
        self.action_space = spaces.Discrete(self.n_answers)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.right = 0, 0
        self.answer = int(self.np_random.integers(self.n_answers))
        return self._obs(), {}

    def step(self, action):
        correct = int(action) == self.answer
        self.t += 1
        self.right += correct
        self.answer = int(self.np_random.integers(self.n_answers))
        done = self.t >= self.length
        info = {"is_success": self.right == self.length} if done else {}
        return self._obs(), float(correct), False, done, info


class ToyImage(_Toy):
    n_answers = 4

    def __init__(self) -> None:
        super().__init__()
        self.observation_space = spaces.Box(0, 255, (16, 16, 3), np.uint8)

    def _obs(self):
        img = np.zeros((16, 16, 3), np.uint8)
        row, col = divmod(self.answer, 2)
        img[row * 8:(row + 1) * 8, col * 8:(col + 1) * 8] = 200
        return img


class ToyDict(_Toy):
    def __init__(self) -> None:
        super().__init__()
        self.observation_space = spaces.Dict({"image": spaces.Box(0, 255, (1, 16, 16), np.uint8),
                                              "vec": spaces.Box(-1, 1, (3,), np.float32)})

    def _obs(self):
        vec = self.np_random.uniform(-1, 1, 3).astype(np.float32)
        vec[0] = abs(vec[0]) * (1 if self.answer else -1)
        return {"image": np.full((1, 16, 16), 128, np.uint8), "vec": vec}


#: kind → (what it is, the layout visnav should give: image (C, H, W) or None, vector width)
KINDS = {
    "uint8_hwc": ("uint8 RGB image, channels last (16, 16, 3)", (3, 16, 16), 0),
    "uint8_chw": ("uint8 RGB image, channels first (3, 16, 16)", (3, 16, 16), 0),
    "float_table": ("float table of 5 vehicles x 5 features (5, 5), as driving envs give", None, 25),
    "float_image": ("float grey image in [0, 1], channels first (1, 16, 16)", (1, 16, 16), 0),
    "vector": ("float vector (4,)", None, 4),
    "dict": ("Dict of a uint8 channels-last camera, a float table and a 1-vector", (3, 16, 16), 26),
    "small_grid": ("uint8 symbolic grid, channels last (6, 6, 3), as grid worlds give", None, 108),
}


class ToyKinds(_Toy):
    def __init__(self, kind: str = "vector", continuous: bool = False) -> None:
        super().__init__()
        self.kind = kind
        if continuous:
            self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        hwc, chw = spaces.Box(0, 255, (16, 16, 3), np.uint8), spaces.Box(0, 255, (3, 16, 16), np.uint8)
        table = spaces.Box(-1.0, 1.0, (5, 5), np.float32)
        self.observation_space = {
            "uint8_hwc": hwc, "uint8_chw": chw, "float_table": table,
            "float_image": spaces.Box(0.0, 1.0, (1, 16, 16), np.float32),
            "vector": spaces.Box(-1.0, 1.0, (4,), np.float32),
            "dict": spaces.Dict({"camera": hwc, "vehicles": table, "speed": spaces.Box(0.0, 1.0, (1,), np.float32)}),
            "small_grid": spaces.Box(0, 255, (6, 6, 3), np.uint8),
        }[kind]

    def step(self, action):
        if isinstance(self.action_space, spaces.Box):
            action = int(np.asarray(action).reshape(-1)[0] > 0)
        return super().step(action)

    def _lit_half(self, shape, axis, value):  # the left (answer 0) or right (answer 1) half lit
        img = np.zeros(shape, np.float32)
        index = [slice(None)] * len(shape)
        half = shape[axis] // 2
        index[axis] = slice(half, None) if self.answer else slice(0, half)
        img[tuple(index)] = value
        return img

    def _table(self):
        rows = self.np_random.uniform(-1, 1, (5, 5)).astype(np.float32)
        rows[0, 0] = (0.5 + 0.5 * abs(rows[0, 0])) * (1 if self.answer else -1)
        return rows

    def _obs(self):
        if self.kind == "uint8_hwc":
            return self._lit_half((16, 16, 3), 1, 200).astype(np.uint8)
        if self.kind == "uint8_chw":
            return self._lit_half((3, 16, 16), 2, 200).astype(np.uint8)
        if self.kind == "float_table":
            return self._table()
        if self.kind == "float_image":
            return self._lit_half((1, 16, 16), 2, 1.0)
        if self.kind == "vector":
            vec = self.np_random.uniform(-1, 1, 4).astype(np.float32)
            vec[0] = (0.5 + 0.5 * abs(vec[0])) * (1 if self.answer else -1)
            return vec
        if self.kind == "dict":
            return {"camera": self._lit_half((16, 16, 3), 1, 200).astype(np.uint8), "vehicles": self._table(),
                    "speed": np.full(1, 0.5, np.float32)}
        grid = np.zeros((6, 6, 3), np.uint8)  # small_grid: the answer is the channel of the marked cells
        grid[..., self.answer] = self.np_random.random((6, 6)) < 0.5
        return grid


for _id, _cls in (("ToyImage-v0", ToyImage), ("ToyDict-v0", ToyDict), ("ToyKinds-v0", ToyKinds)):
    if _id not in gym.registry:
        gym.register(_id, entry_point=_cls)
