"""`mortar view RUN_DIR`: replay a finished run in the web view, with a time slider."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    v = sub.add_parser("view", help="replay a finished run in the web view",
                       description="Serve the web view of a finished run (its directory's "
                                   "execution.jsonl, plan.json, summary.json, world.json) with "
                                   "a time slider, until Ctrl-C.")
    v.add_argument("run_dir", metavar="RUN_DIR", help="output directory of mortar run/demo")
    v.add_argument("--plan", default=None, metavar="PLAN",
                   help="plan file (default: RUN_DIR/plan.json)")
    v.add_argument("--mission", default=None, metavar="FILE",
                   help="mission file for the arena and piles (default: found by the plan's "
                        "mission name in configs/missions/)")
    v.add_argument("--view", default="8765", metavar="[HOST:]PORT",
                   help="where to serve (default 127.0.0.1:8765; port 0 picks a free one)")
    v.add_argument("--view-linger", type=float, default=None, metavar="SECONDS",
                   help="stop serving after this many seconds (default: until Ctrl-C)")
    v.set_defaults(handler=cmd_view)


def cmd_view(args: argparse.Namespace) -> int:
    from executive.view.replay import ReplaySource
    from executive.view.server import ViewServer, parse_address, wait_for

    host, port = parse_address(args.view)
    source = ReplaySource(args.run_dir, args.plan, args.mission)
    server = ViewServer(source, host, port).start()
    print(f"view: {server.url} (replay of {args.run_dir}: {len(source.records)} records, "
          f"{source.t_end:.1f} s of plan time); Ctrl-C to stop", flush=True)
    try:
        wait_for(args.view_linger)
    finally:
        server.stop()
    return 0
