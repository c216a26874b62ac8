"""The process hosting one mission machine: `python -m fsm.run -c CONFIG [--service NAME]`.

Kept apart from the `brickwork` CLI so that a restart after a kill imports only what the
machine uses (runtime, transitions, sqlite3; no open3d, no filterpy): it is back at work
in a few hundred milliseconds.
"""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fsm.run", description=__doc__.splitlines()[0])
    ap.add_argument(
        "-c", "--config", required=True, help="runtime TOML with a [services.<name>] mission"
    )
    ap.add_argument("--service", default="mission", help="the mission's service name in the config")
    args = ap.parse_args(argv)
    from runtime import BrickworkError, load_config
    from runtime.service import main_for

    try:
        config = load_config(args.config)
        config.service(args.service)
    except BrickworkError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    return main_for(config, [args.service], args.service)


if __name__ == "__main__":
    sys.exit(main())
