"""Task-space boxes in which pick and place positions are sampled."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TaskBox:
    """An axis-aligned box of end-effector positions (world frame, metres)."""

    name: str
    lower: tuple[float, float, float]
    upper: tuple[float, float, float]

    def sample(self, count: int, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.lower, self.upper, (count, 3))


#: The method's box (thesis section 4.2.3): objects on both sides of the robot.
SEED_BOX = TaskBox("seed", (-0.8, -0.3, 0.2), (0.8, 0.3, 0.8))
#: A table top in front of the robot, within reach of both arms.
TABLETOP_BOX = TaskBox("tabletop", (0.3, -0.3, 0.1), (0.65, 0.3, 0.4))

BOXES = {box.name: box for box in (SEED_BOX, TABLETOP_BOX)}


def get_box(name: str) -> TaskBox:
    if name not in BOXES:
        raise ValueError(f"unknown box {name!r}; known boxes: {', '.join(BOXES)}")
    return BOXES[name]
