"""``gcs formation check``: a formation file against its theorem's conditions, as a table (or JSON),
and the nearest gains that pass when one fails (:func:`gcs.suggest.suggest_gains`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def cmd_formation_check(args: argparse.Namespace) -> int:
    """``gcs formation check FILE [--json]``: 0 if every condition passes, 1 if one fails, 2 if invalid."""
    from rich.console import Console
    from rich.table import Table

    from autopilot.scenario import ScenarioError, load_scenario

    console = Console()
    try:
        scn = load_scenario(args.file)
    except ScenarioError as e:
        console.print(f"[red]invalid:[/] {e}")
        return 2
    if args.json:
        passed = all(v.passed for v in scn.verdicts)
        suggested = None if passed else {k: v for k, (v, _) in suggested_changes(args.file).items()}
        print(json.dumps({"file": args.file, "law": scn.law.name, "passed": passed,
                          "conditions": [v.as_dict() for v in scn.verdicts], "suggested_gains": suggested},
                         indent=2))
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
        sug = suggested_changes(args.file)
        if sug:
            console.print("nearest gains that pass: " + ", ".join(f"{k} = {v:.6g} (was {g0:g})" for k, (v, g0)
                                                                 in sug.items()))
        else:
            console.print("no gain change found near these that makes every condition pass (a search by "
                          "factors of the file's gains: the failures may not be about gains)")
    return 1 if bad else 0


def suggested_changes(file: str) -> dict[str, tuple[float, float]]:
    """The changed gains of the nearest passing set: name -> (suggested, file's)."""
    import yaml

    from autopilot.scenario import builtin_path

    from .suggest import suggest_gains

    path = builtin_path(file) or Path(file)
    data = yaml.safe_load(path.read_text())
    g = suggest_gains(data, source=str(path))
    if not g:
        return {}
    g0 = data["formation"]["gains"]
    return {k: (v, float(g0[k])) for k, v in g.items() if abs(v - float(g0[k])) > 1e-9 * max(1.0, abs(v))}
