"""`ecoswarm bench reliability`: run every reliability section and write one markdown report.

Usage: ``ecoswarm bench reliability [--quick] [--only NAME ...] [--out FILE]``. ``--quick``
runs shortened versions (minutes instead of the full soak); the default is the full run.
"""

from __future__ import annotations

import argparse
import importlib
import platform
import sys
import time
import traceback
from datetime import UTC, datetime
from pathlib import Path

from ecoswarm.reliability import Section

SECTIONS = ("signing", "links", "fuzz", "crash", "shared_db", "security", "soak")


def _run_section(name: str, quick: bool) -> Section:
    t0 = time.monotonic()
    try:
        module = importlib.import_module(f"ecoswarm.reliability.{name}")
        section = module.run(quick)
    except Exception:  # a section that breaks is reported, the others still run
        return Section(name, "```\n" + traceback.format_exc() + "```\n", False)
    wall = time.monotonic() - t0
    return Section(section.title, section.markdown + f"\n_Section wall time: {wall:.0f} s._\n",
                   section.goals_met, section.figures)


def render(sections: list[Section], quick: bool) -> str:
    lines = [
        "# ecoswarm reliability report",
        "",
        f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC · {platform.node()} · "
        f"Python {platform.python_version()} · {'quick' if quick else 'full'} run",
        "",
        "| section | goals |",
        "|---|---|",
    ]
    lines += [f"| {s.title} | {'met' if s.goals_met else '**NOT met**'} |" for s in sections]
    for s in sections:
        lines += ["", f"## {s.title}", "", s.markdown.rstrip()]
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="ecoswarm bench reliability", description=__doc__)
    ap.add_argument("--quick", action="store_true", help="shortened runs (minutes)")
    ap.add_argument("--only", nargs="+", choices=SECTIONS, default=list(SECTIONS))
    ap.add_argument("--out", type=Path, default=Path("artifacts/reliability.md"))
    args = ap.parse_args(argv)
    sections = []
    for name in args.only:
        print(f"== {name} ...", flush=True)
        section = _run_section(name, args.quick)
        print(section.markdown, flush=True)
        sections.append(section)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(render(sections, args.quick))
    tmp.replace(args.out)
    print(f"report written to {args.out}")
    return 0 if all(s.goals_met for s in sections) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
