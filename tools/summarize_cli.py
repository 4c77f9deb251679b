"""Recompute summary.json from an MCAP log alone (the same SummaryBuilder the launcher feeds live).

  agv-fleet summarize DIR/fleet.mcap            prints the summary as JSON
  agv-fleet summarize DIR/fleet.mcap -o s.json  writes it instead
  agv-fleet summarize DIR/fleet.mcap --plot trajectories.png

The launcher adds wall-clock fields to `timing` (wall_s, rtf) and the children's `exit_codes`;
a log has neither, so only `without_timing()` of the two summaries is comparable.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from agv_tools.mcap_log import McapLog
from agv_tools.summary_builder import SummaryBuilder

from agv_agent.protocol import DropCounter


def builder_from_log(path: Path, drops: DropCounter | None = None) -> tuple[SummaryBuilder,
                                                                             McapLog]:
    """Feed every decodable message of the log, in arrival order, to a SummaryBuilder."""
    log = McapLog(path)
    builder = SummaryBuilder()
    for m, msg in log.decoded(drops):
        if m.msg_type != "config":
            builder.feed(m.msg_type, msg)
    return builder, log


def summarize(path: Path) -> dict:
    return builder_from_log(path)[0].summary()


def add_arguments(p) -> None:
    p.add_argument("input", help="an .mcap log")
    p.add_argument("-o", "--output", help="write summary.json here instead of printing it")
    p.add_argument("--plot", metavar="PNG", help="also draw trajectories.png from the log")


def main(args) -> int:
    path = Path(args.input)
    if not path.exists():
        print(f"error: {path}: no such file", file=sys.stderr)
        return 2
    drops = DropCounter()
    builder, log = builder_from_log(path, drops)
    if log.truncated:
        print(f"warning: {path} is truncated ({log.error}); summarised up to its last chunk",
              file=sys.stderr)
    if drops.total():
        print(f"warning: {drops.total()} messages failed validation ({drops.last_error})",
              file=sys.stderr)
    text = json.dumps(builder.summary(), indent=2) + "\n"
    if args.output:
        Path(args.output).write_text(text)
    else:
        sys.stdout.write(text)
    if args.plot:
        from agv_tools.plot import plot_run

        plot_run(builder, Path(args.plot))
    return 0
