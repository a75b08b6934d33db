"""``visnav scenarios list|show``: the scenario suite."""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from visnav.commands import CLIError, count, writing_to
from visnav.util import atomic_write_bytes

LIST_COLUMNS = ("id", "split", "group", "layout_kind", "layout", "obstacle_type", "lighting", "weather", "n_dynamic",
                "seed", "route_length")


def _list(args: argparse.Namespace) -> None:
    from visnav.sim.suite import SUITE_ALIASES, SUITE_NAMES, suite_rows

    if args.suite not in SUITE_NAMES and args.suite not in SUITE_ALIASES:
        raise CLIError(f"unknown suite '{args.suite}' (known: {', '.join((*SUITE_NAMES, *SUITE_ALIASES))})")
    rows = suite_rows(args.suite)
    if args.split != "all":
        rows = [r for r in rows if r["split"] == args.split]
    if args.json:
        print(json.dumps(rows))
        return
    print("| " + " | ".join(LIST_COLUMNS) + " |")
    print("|" + "---|" * len(LIST_COLUMNS))
    for r in rows:
        cells = [f"{r[c]:.1f}" if isinstance(r[c], float) else str(r[c]) for c in LIST_COLUMNS]
        print("| " + " | ".join(cells) + " |")
    print(f"\n{len(rows)} instances")


def _show(args: argparse.Namespace) -> None:
    from visnav.envs.preview import render_instance_png
    from visnav.sim.suite import find_instance

    try:
        find_instance(args.id)
    except KeyError as exc:
        raise CLIError(f"unknown scenario id '{args.id}' (see 'visnav scenarios list')") from exc
    out = Path(args.out)
    if out.suffix.lower() != ".png":  # OpenCV picks the format by the suffix and has no writer for most
        raise CLIError(f"--out must name a .png file, got {out}")
    # rendered into a folder of our own, then written all at once: an unwritable --out is then an OSError that
    # names it (OpenCV only returns False) and a failed write leaves no half-written PNG
    with tempfile.TemporaryDirectory() as tmp:
        data = render_instance_png(args.id, Path(tmp) / "scene.png", width=args.width, height=args.height).read_bytes()
    with writing_to("--out", out):
        atomic_write_bytes(out, data)
    print(f"wrote {out}")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("scenarios", help="list or show the scenario-suite instances",
                       description="The versioned scenario suite: 1,000 instances (train/test 800/200, out of "
                                   "distribution) and the named evaluation suites.")
    verbs = p.add_subparsers(dest="scenarios_verb", required=True, parser_class=type(p))
    ls = verbs.add_parser("list", help="list instances", description="List suite instances, one row each.")
    ls.add_argument("--json", action="store_true", help="print a JSON list of objects instead of a table")
    ls.add_argument("--suite", default="train_test",
                    help="train_test (the 1,000-instance suite) or a named suite: sim, extreme, robustness, urban")
    ls.add_argument("--split", default="all", choices=["train", "test", "all"], help="which split to list")
    ls.set_defaults(func=_list)
    show = verbs.add_parser("show", help="render one instance to a PNG",
                            description="Render an instance: camera view at the start beside the top-down map.")
    show.add_argument("id", help="instance id, e.g. sim-0042 (see 'visnav scenarios list')")
    show.add_argument("--out", required=True, help="PNG file to write")
    show.add_argument("--width", type=count, default=160, help="camera width in pixels")
    show.add_argument("--height", type=count, default=120, help="camera height in pixels")
    show.set_defaults(func=_show)
