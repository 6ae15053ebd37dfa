"""``lrmpc scenario [NAME|FILE]``: list the built-in scenarios or print one, fully resolved, as YAML.

The printed YAML is a valid scenario file: copy it, edit it, and pass the file to any command.
"""

from __future__ import annotations

import sys


def add_parser(sub) -> None:
    p = sub.add_parser("scenario", help="list scenarios, or print one fully resolved as a YAML scenario file")
    p.add_argument("spec", nargs="?", help="scenario name or .yaml/.json file (omit to list the built-ins)")
    p.set_defaults(run=run)


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def run(args) -> int:
    import yaml

    from lrmpc.sim.scenario import BUILTIN_NAMES, builtin_scenario, load_scenario

    if args.spec is None:
        for name in BUILTIN_NAMES:
            s = builtin_scenario(name)
            lo, hi = s.crowd.n_humans
            print(
                f"{name:18s} {len(s.obstacles)} obstacle(s), {lo}-{hi} {s.crowd.model} humans, "
                f"{'aware' if s.crowd.aware else 'unaware'} of the robot, {s.crowd.layout.kind} layout"
            )
        return 0
    scenario = load_scenario(args.spec)
    yaml.safe_dump(_plain(scenario.to_dict()), sys.stdout, sort_keys=False, default_flow_style=None)
    return 0
