"""The one table of the report's names: the labels of the stages' ids (the timing stage's checkers, the
planning stage's validators, repair and trajectory methods) and of their columns with the units they are
shown in. The stages write ids and SI units (seconds, radians); only the report makes labels, here, and
nothing parses a label back."""

from __future__ import annotations

import pandas as pd

# timing.csv's checkers that are not models (pipeline.deployment.decision) -> labels
CHECKERS = {"fcl": "FCL {geometry}", "coal": "coal {geometry} (compiled)", "spheres": "spheres, {k} per link"}
AT_SCALE = "{model} (pool)"  # a model retrained on the export stage's pool
# (checker, role, batched) of motion_planning.ValidatorId -> its label; {model} is the learned model
VALIDATORS = {
    ("fcl", "", False): "FCL precise, per state",
    ("fcl", "", True): "FCL precise, batched edges",
    ("fcl_simplified", "", False): "FCL simplified, per state",
    ("coal", "", False): "coal precise (compiled), per state",
    ("learned", "alone", True): "{model} alone (safe threshold), batched edges",
    ("learned", "verified", False): "{model} verified (coal), per state",
    ("learned", "cascade", False): "{model} cascade (coal), per state",
    ("learned", "first", True): "{model} first on batched edges, coal confirms",
}
# a validator's group (the planning figure's markers, the robots study's rows) -> its label: its checker,
# or for a learned model whether it plans alone or in front of coal (any role but alone)
GROUPS = {
    "fcl": "FCL",
    "fcl_simplified": "FCL simplified",
    "coal": "coal",
    "alone": "learned alone",
    "fronted": "learned + coal",
}
# planning.csv's measurement columns -> (label, factor from the stored unit), in the report's order
PLANNING_COLUMNS = {
    "queries": ("queries", 1),
    "success": ("success", 1),
    "endpoints_rejected": ("endpoints rejected", 1),
    "checker_share": ("checker share", 1),
    "calls_median": ("calls median", 1),
    "configurations_median": ("configurations median", 1),
    "length_raw": ("length raw", 1),
    "length_simplified": ("length simplified", 1),
    "colliding_paths": ("colliding paths", 1),
    "worst_penetration": ("worst penetration [rad]", 1),
    "edges": ("edges", 1),
    "edges_flagged": ("edges flagged", 1),
    "flagged_time_share": ("flagged time share", 1),
    "states_passed_to_coal": ("states passed to coal", 1),
    "edges_confirmed": ("edges confirmed", 1),
    "plan_median": ("plan median [ms]", 1000),
    "plan_p90": ("plan p90 [ms]", 1000),
    "simplify_median": ("simplify median [ms]", 1000),
}
# repair.csv's and trajopt.csv's methods (pipeline.deployment.repairs, planner_bench) -> labels
METHODS = {
    "descent": "gradient descent ({model})",
    "rejection_sampling": "rejection sampling",
    "trajopt": "trajectory optimisation ({model} logit)",
    "rrt": "RRTConnect + simplification (" + VALIDATORS[("fcl", "", True)] + ")",
}


def _text(x) -> str:
    """An id field as read back from a CSV: an empty string comes back NaN."""
    return "" if pd.isna(x) else str(x)


def checker(r) -> str:
    """The label of a timing.csv row's checker from its ids: a model's name (marked when at scale), or
    the exact checker on its geometry, or the sphere cover with its spheres per link."""
    if r.checker == "spheres":
        return CHECKERS["spheres"].format(k=int(r.spheres_per_link))
    if r.checker in CHECKERS:
        return CHECKERS[r.checker].format(geometry=r.geometry)
    return AT_SCALE.format(model=r.checker) if not pd.isna(r.at_scale) and bool(r.at_scale) else r.checker


def validator(r) -> str:
    """The label of a validator from its id fields (a row of plans.csv or planning.csv, or a ValidatorId)."""
    return VALIDATORS[(r.checker, _text(r.role), bool(r.batched))].format(model=_text(r.model))


def group_id(r) -> str:
    """A validator's group (a key of GROUPS) from its id fields."""
    if r.checker != "learned":
        return r.checker
    return "alone" if r.role == "alone" else "fronted"


def group(r) -> str:
    """The group label of a validator from its id fields."""
    return GROUPS[group_id(r)]


def method(r) -> str:
    """The label of a repair or trajectory method from its row's `method` and `model`."""
    return METHODS[r.method].format(model=_text(r.model))
