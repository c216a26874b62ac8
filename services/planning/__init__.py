"""UGV wall planning: build order (exact and greedy), storage logistics, orange segment.

Pure core: `blueprint`, `wall`, `build_order`, `greedy`, `storage`, `orange`, `plan`,
`render` (OpenCV pictures). `service` exposes it over RPC; `cli` adds `brickwork plan`.
"""

# The names below load on first use (PEP 562), so that importing a light submodule such as
# `services.planning.messages` (the state machine's process does) does not pull in numpy.
_WHERE = {
    "Blueprint": "blueprint", "load_blueprint": "blueprint", "parse_blueprint": "blueprint",
    "random_blueprint": "blueprint", "BuildPlan": "build_order", "optimal_plan": "build_order",
    "PlannerConfig": "config", "in_reach": "config", "BlueprintError": "errors",
    "PlanningError": "errors", "greedy_plan": "greedy", "WallPlan": "plan", "plan_wall": "plan",
    "to_dict": "plan", "to_text": "plan", "StoragePlan": "storage", "plan_storage": "storage",
    "Wall": "wall", "build_wall": "wall",
}  # fmt: skip


def __getattr__(name: str) -> object:
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value
    return value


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
