"""The paper's configuration-space maps: a grid over two joints, the other joints at the robot's default
configuration (zero, or mid-range where a range excludes zero), labelled by FCL and by the models."""

from __future__ import annotations

import numpy as np

from pipeline.engine.errors import ConfigError
from pipeline.labelling.robot import Robot


def map_joints(bot: Robot, joints: list[str] | None, collides=None, probe: int = 24) -> tuple[int, int]:
    """Indices of the map's two joints. None = the 2nd and 3rd configuration joints (theta2 x theta3, the
    paper's), or where `collides` (q -> bool labels) finds no collision on a probe x probe grid of them, the
    first pair in joint order whose grid holds collisions (a map of an idle pair shows nothing)."""
    names = list(bot.joint_names)
    if joints is None:
        if len(names) < 3:
            raise ConfigError(
                f"cspace.joints: robot {bot.name!r} has {len(names)} configuration joints "
                f"{names}; name the map's two joints"
            )
        pairs = [(1, 2)] + [
            (i, j) for i in range(len(names)) for j in range(i + 1, len(names)) if (i, j) != (1, 2)
        ]
        if collides is None:
            return pairs[0]
        return next((pair for pair in pairs if collides(grid(bot, pair, probe)[0]).any()), pairs[0])
    bad = [j for j in joints if j not in names]
    if bad or joints[0] == joints[1]:
        raise ConfigError(
            f"cspace.joints: {bad or joints} must be two different configuration joints of {names}"
        )
    return names.index(joints[0]), names.index(joints[1])


def grid(bot: Robot, axes: tuple[int, int], resolution: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q (resolution^2, dof), x values, y values): joint axes[0] along x, axes[1] along y, row-major in y
    (an image's rows), both over their sampling ranges; every other joint at the default configuration."""
    (i, j), lo, hi = axes, bot.lower, bot.upper
    xs, ys = np.linspace(lo[i], hi[i], resolution), np.linspace(lo[j], hi[j], resolution)
    q = np.repeat(bot.default_configuration()[None], resolution * resolution, axis=0)
    gx, gy = np.meshgrid(xs, ys)
    q[:, i], q[:, j] = gx.ravel(), gy.ravel()
    return q, xs, ys
