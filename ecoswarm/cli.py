"""The `ecoswarm` command: one entry point, one subcommand per role.

Each subcommand lives in the package that owns it and exposes ``main(argv) -> int``; this
module only dispatches, importing the owner lazily so that ``ecoswarm sitl`` does not pay for
cvxpy and ``ecoswarm plan`` does not pay for the MAVLink stack.
"""

from __future__ import annotations

import importlib
import sys

SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "sitl": ("firmware_sitl.cli", "run the emulated autopilot(s) with a MAVLink endpoint"),
    "plan": ("companion.planning.cli", "plan a scenario JSON file and write the result"),
    "reproduce": ("companion.planning.reproduce", "regenerate the thesis experiments"),
    "companion": ("companion.cli", "run the companion-computer service"),
    "gcs": ("gcs.cli", "run the browser ground control station"),
    "demo": ("ecoswarm.demo", "start SITL vehicles, companion and GCS on localhost"),
    "campaign": ("ecoswarm.campaign.cli", "run a campaign spec on Dask; `campaign report DIR`"),
    "bench": ("ecoswarm.bench", "benchmarks that print their figures (sitl, plan, ...)"),
    "keys": ("ecoswarm_common.keys", "MAVLink signing keys, one per vehicle (new, rotate, list)"),
    "faultproxy": ("ecoswarm.faultproxy", "a lossy MAVLink link (drop, duplicate, delay, cut)"),
}


def _usage() -> str:
    lines = ["usage: ecoswarm <command> [options]", "", "commands:"]
    lines += [f"  {name:<10} {text}" for name, (_, text) in SUBCOMMANDS.items()]
    lines += ["", "Run `ecoswarm <command> --help` for the options of one command."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(_usage())
        return 0
    name, rest = args[0], args[1:]
    if name not in SUBCOMMANDS:
        print(f"ecoswarm: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module_name, _ = SUBCOMMANDS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            print(f"ecoswarm: `{name}` is not built yet ({module_name} missing)", file=sys.stderr)
            return 2
        raise
    return int(module.main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
