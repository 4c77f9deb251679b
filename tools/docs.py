"""Write the docs that are generated from the code.

  agv-fleet docs            write docs/protocol.md (agv_agent/protocol.py) and docs/scenarios.md
                            (the scenario loader and the parameter dataclasses)
  agv-fleet docs --check    change nothing; exit 1 when a generated doc is out of date
"""
from __future__ import annotations

import sys
from pathlib import Path

DEFAULT_OUT = Path("docs")


def generated() -> dict[str, str]:
    """File name -> its generated text."""
    from agv_tools import protocol_doc, scenario_doc

    return {"protocol.md": protocol_doc.render(), "scenarios.md": scenario_doc.render()}


def add_arguments(parser) -> None:
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help="folder to write to (default docs)")
    parser.add_argument("--check", action="store_true",
                        help="change nothing; exit 1 when a generated doc differs from the code")


def main(args) -> int:
    stale = []
    for name, text in generated().items():
        path = args.out / name
        try:
            old = path.read_text() if path.exists() else None
        except OSError as exc:
            print(f"error: {path}: cannot read: {exc}", file=sys.stderr)
            return 2
        if old == text:
            continue
        stale.append(str(path))
        if not args.check:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            print(f"wrote {path}")
    if args.check and stale:
        print(f"error: out of date: {', '.join(stale)}: run `agv-fleet docs` and commit the "
              "result", file=sys.stderr)
        return 1
    return 0
