"""UGV wall planning: build order (exact and greedy), storage logistics, orange segment.

Pure core: `blueprint`, `wall`, `build_order`, `greedy`, `storage`, `orange`, `plan`,
`render` (OpenCV pictures). `service` exposes it over RPC; `cli` adds `brickwork plan`.
"""

from .blueprint import Blueprint, load_blueprint, parse_blueprint, random_blueprint
from .build_order import BuildPlan, optimal_plan
from .config import PlannerConfig, in_reach
from .errors import BlueprintError, PlanningError
from .greedy import greedy_plan
from .plan import WallPlan, plan_wall, to_dict, to_text
from .storage import StoragePlan, plan_storage
from .wall import Wall, build_wall

__all__ = [
    "Blueprint",
    "BlueprintError",
    "BuildPlan",
    "PlannerConfig",
    "PlanningError",
    "StoragePlan",
    "Wall",
    "WallPlan",
    "build_wall",
    "greedy_plan",
    "in_reach",
    "load_blueprint",
    "optimal_plan",
    "parse_blueprint",
    "plan_storage",
    "plan_wall",
    "random_blueprint",
    "to_dict",
    "to_text",
]
