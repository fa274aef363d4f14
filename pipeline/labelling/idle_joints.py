"""Configuration joints that change nothing, left out of a robot's inputs when `robot.joints` is null:
a joint that moves no link of a checked pair relative to the other, or whose re-randomisation changes
no label of random configurations (TIAGo's wheels, each turning about its own axis). The second can only
promise a bound: a joint that changes 1 label in 2,000 passes 2,000 samples about a third of the time, so
its reason gives the 95 % upper bound on what it changes, and a joint that changes any label is kept."""

from __future__ import annotations

import numpy as np

from pipeline.engine.errors import RobotError
from pipeline.labelling.collision import SelfCollisionChecker
from pipeline.labelling.robot import Robot, load_robot


def idle_joints(checker: SelfCollisionChecker, n: int, seed: int) -> dict[str, str]:
    """Joint -> why it changes nothing, for the checker's robot and its checked pairs; `n` random
    configurations (drawn with `seed`) are relabelled once per joint with that joint re-drawn."""
    if not checker.acm.enabled:  # nothing to judge by: the labelling raises, naming the matrix
        return {}
    robot = checker.robot
    moving = robot.moving_joints()
    rng = np.random.default_rng(seed)
    q = robot.sample(n, rng)
    labels = checker.check(q)
    idle = {}
    for i, joint in enumerate(robot.joint_names):
        if not any((joint in moving[a]) != (joint in moving[b]) for a, b in checker.acm.enabled):
            idle[joint] = "moves no link of a checked pair relative to the other"
            continue
        redrawn = q.copy()
        redrawn[:, i] = rng.uniform(robot.lower[i], robot.upper[i], n)
        if np.array_equal(checker.check(redrawn), labels):
            idle[joint] = (
                f"re-drawing it changed none of {n} random configurations' labels: it changes fewer than "
                f"{change_bound(n):.2%} of them (95 % upper bound); name the joints in robot.joints to keep it"
            )
    return idle


def change_bound(n: int, confidence: float = 0.95) -> float:
    """The one-sided Clopper-Pearson upper bound on the share of labels a joint changes when re-drawing it
    changed none of `n`: 1 - (1 - confidence)^(1/n) (about 3/n at 95 %)."""
    return 1.0 - (1.0 - confidence) ** (1.0 / n)


def active_robot(
    urdf: str | None, joints, ranges, packages, acm: dict, idle_samples: int
) -> tuple[Robot, dict[str, str]]:
    """(the robot of the params, idle joints left out; those joints, each with why). Named `joints` stay,
    idle or not; `acm` holds the allowed-collision matrix settings (its seed also draws the configurations)."""
    bot = load_robot(urdf, joints, ranges, packages)
    if joints is not None or not idle_samples:
        return bot, {}
    idle = idle_joints(SelfCollisionChecker(bot, "precise", **acm), idle_samples, acm["seed"])
    if len(idle) == bot.dof:
        raise RobotError(
            f"robot {bot.name!r}: no configuration joint changes a label ({idle}); name the joints in robot.joints"
        )
    if idle:
        ranges = {j: r for j, r in (ranges or {}).items() if j not in idle}
        bot = load_robot(urdf, [j for j in bot.joint_names if j not in idle], ranges, packages)
    return bot, idle
