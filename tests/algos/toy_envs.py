"""Third-party-style toy envs for the generality tests (imported via ``tests.algos.toy_envs:ID``).

``ToyImage-v0``: a channels-last uint8 RGB image with one lit quadrant; the right action is its index (4).
``ToyDict-v0``: a Dict of a grey image and a 3-vector; the right action is ``vec[0] > 0``.
Both: +1 per right action, 8 steps per episode (truncation), ``is_success`` when all were right.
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


for _id, _cls in (("ToyImage-v0", ToyImage), ("ToyDict-v0", ToyDict)):
    if _id not in gym.registry:
        gym.register(_id, entry_point=_cls)
