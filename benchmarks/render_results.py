"""Write docs/benchmarks.md from benchmarks/results/*.json, so that no figure in the docs drifts from its measurement.

    .venv/bin/python benchmarks/render_results.py [--check]

Each results file becomes one section: the benchmark script's own description (its docstring's first paragraph),
the date and machine the file records, and its figures as tables. A results file `NAME.json` (or `NAME_*.json`)
is written by `benchmarks/NAME.py`. `--check` exits 1 when docs/benchmarks.md is not what this script would write
(CI runs it, so a new measurement always lands together with its page).
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
IMAGES = ROOT / "docs" / "images"
OUT = ROOT / "docs" / "benchmarks.md"
# Keys every results file carries; they head the section instead of being tabled.
HEADER_KEYS = ("date", "machine")
MAX_TABLE_ROWS = 80


def number(value: Any) -> str:
    """A figure as a person reads it: three significant digits for fractions, integers as they are."""
    if isinstance(value, bool) or value is None:
        return "" if value is None else ("yes" if value else "no")
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value != value:  # NaN
            return "n/a"
        if abs(value) >= 1000 or value == int(value) and abs(value) >= 100:
            return f"{value:,.0f}"
        return f"{value:.3g}"
    if isinstance(value, list) and all(isinstance(v, (int, float)) for v in value):
        return "[" + ", ".join(number(v) for v in value) + "]"
    text = str(value) if not isinstance(value, (dict, list)) else json.dumps(value)
    return text.replace("|", "\\|").replace("\n", " ")


def scalar(value: Any) -> bool:
    return not isinstance(value, (dict, list)) or (
        isinstance(value, list) and len(value) <= 4 and all(isinstance(v, (int, float)) for v in value)
    )


def fits_a_cell(value: Any) -> bool:
    """A table row holds a scalar, or a flat dict as `key.sub` columns; anything deeper gets its own section."""
    return scalar(value) or isinstance(value, dict) and all(scalar(v) for v in value.values())


def table(rows: list[dict[str, Any]], *, first: str | None = None) -> list[str]:
    """A markdown table of dict rows: one column per scalar key (in first-seen order); nested values are flattened
    one level as `key.sub`."""
    flat = []
    for row in rows:
        cells: dict[str, Any] = {}
        for key, value in row.items():
            if isinstance(value, dict) and all(scalar(v) for v in value.values()):
                cells.update({f"{key}.{sub}": v for sub, v in value.items()})
            elif scalar(value):
                cells[key] = value
        flat.append(cells)
    columns: list[str] = []
    for cells in flat:
        columns += [c for c in cells if c not in columns]
    if first is not None:
        columns = [first] + [c for c in columns if c != first]
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for cells in flat[:MAX_TABLE_ROWS]:
        lines.append("| " + " | ".join(number(cells.get(c)) for c in columns) + " |")
    if len(flat) > MAX_TABLE_ROWS:
        lines.append(f"\n({len(flat) - MAX_TABLE_ROWS} more rows in the results file)")
    return lines + [""]


def render_value(name: str, value: Any, depth: int) -> list[str]:
    """Markdown for one top-level (or nested) entry of a results file."""
    heading = "#" * min(3 + depth, 6) + f" {name}"
    if scalar(value):
        return [f"- **{name}:** {number(value)}"]
    if isinstance(value, list):
        if value and all(isinstance(v, dict) for v in value):
            return ["", heading, "", *table(value)]
        return [f"- **{name}:** " + ", ".join(number(v) for v in value)]
    scalars = {k: v for k, v in value.items() if scalar(v)}
    nested = {k: v for k, v in value.items() if not scalar(v)}
    # A dict of like dicts (method -> metrics) reads best as one table, a row per key.
    if nested and not scalars and all(isinstance(v, dict) for v in nested.values()):
        if all(all(fits_a_cell(x) for x in v.values()) for v in nested.values()):
            return ["", heading, "", *table([{"": key, **v} for key, v in nested.items()], first="")]
    lines = ["", heading, ""]
    lines += [f"- **{k}:** {number(v)}" for k, v in scalars.items()]
    for key, sub in nested.items():
        lines += render_value(key, sub, depth + 1)
    return lines


def script_for(results: Path) -> Path | None:
    stem = results.stem
    while stem:
        candidate = ROOT / "benchmarks" / f"{stem}.py"
        if candidate.is_file():
            return candidate
        stem = stem.rpartition("_")[0]
    return None


def description(script: Path | None) -> str:
    """The first paragraph of the script's docstring that is prose (not its command line)."""
    if script is None:
        return ""
    docstring = ast.get_docstring(ast.parse(script.read_text())) or ""
    paragraphs = [p.strip() for p in docstring.split("\n\n") if p.strip()]
    prose = [p for p in paragraphs if not p.startswith((".venv", "nice", "python"))]
    return " ".join(prose[0].split()) if prose else ""


def section(results: Path) -> list[str]:
    data = json.loads(results.read_text())
    script = script_for(results)
    command = f"`benchmarks/{script.name}`" if script else "no script"
    lines = [f"## {results.stem.replace('_', ' ')}", ""]
    if text := description(script):
        lines += [text, ""]
    recorded = ", ".join(f"{k}: {data[k]}" for k in HEADER_KEYS if k in data)
    lines += [f"Written by {command} to `benchmarks/results/{results.name}`. {recorded}."]
    for image in sorted(IMAGES.glob(f"{results.stem.replace('_', '-')}*.png")):
        lines += ["", f"![{image.stem}](images/{image.name})"]
    body: list[str] = []
    for key, value in data.items():
        if key not in HEADER_KEYS:
            body += render_value(key, value, 0)
    return lines + [""] + body + [""]


def render() -> str:
    lines = [
        "# Benchmarks",
        "",
        "Every figure below is read from a results file in `benchmarks/results/`, written by the benchmark script",
        "named in its section, on the machine and date that file records. This page is generated by",
        "`benchmarks/render_results.py`; edit the scripts, not this page.",
        "",
    ]
    for results in sorted(RESULTS.glob("*.json")):
        lines += section(results)
    return "\n".join(lines).rstrip() + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail when docs/benchmarks.md is out of date")
    args = parser.parse_args()
    text = render()
    if args.check:
        if not OUT.is_file() or OUT.read_text() != text:
            print("docs/benchmarks.md is out of date: run benchmarks/render_results.py", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    print(OUT.relative_to(ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
