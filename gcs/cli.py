"""``gcs`` command line. ``gcs formation check FILE`` validates a formation or scenario file against
the chosen theorem's conditions without flying and explains every failure."""

from __future__ import annotations

import argparse
import json
import sys


def _cmd_formation_check(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from sim.scenario import ScenarioError, load_scenario

    console = Console()
    try:
        scn = load_scenario(args.file)
    except ScenarioError as e:
        console.print(f"[red]invalid:[/] {e}")
        return 2
    if args.json:
        print(json.dumps({"file": args.file, "law": scn.law.name, "passed": all(v.passed for v in scn.verdicts),
                          "conditions": [v.as_dict() for v in scn.verdicts]}, indent=2))
    else:
        table = Table(title=f"{args.file}: law {scn.law.name} {scn.law.equations}, {scn.n} vehicle(s)")
        table.add_column("condition")
        table.add_column("equation")
        table.add_column("result")
        table.add_column("detail")
        for v in scn.verdicts:
            table.add_row(v.name, v.equation, "[green]pass[/]" if v.passed else "[red]FAIL[/]", v.detail)
        console.print(table)
    bad = [v for v in scn.verdicts if not v.passed]
    if bad and not args.json:
        console.print(f"[red]{len(bad)} condition(s) fail[/]")
    return 1 if bad else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="gcs", description="VTOL formation ground station")
    sub = parser.add_subparsers(dest="command", required=True)
    fm = sub.add_parser("formation", help="formation files")
    fsub = fm.add_subparsers(dest="action", required=True)
    ck = fsub.add_parser("check", help="check a formation/scenario file against its theorem's conditions")
    ck.add_argument("file")
    ck.add_argument("--json", action="store_true", help="machine-readable verdicts")
    args = parser.parse_args(argv)
    if args.command == "formation" and args.action == "check":
        return _cmd_formation_check(args)
    parser.error("unknown command")
    return 2


if __name__ == "__main__":
    sys.exit(main())
