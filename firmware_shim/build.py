"""Firmware builds and measurements of the controller for the Pixhawk 6X's Cortex-M7.

    python -m firmware_shim.build firmware   # cross build (float + double), out/firmware/size.json
    python -m firmware_shim.build wcet       # record + replay on the emulated M7: out/wcet.json,
                                             # and the host latency benchmark: out/latency.json
    python -m firmware_shim.build latency    # only the host latency benchmark
    python -m firmware_shim.build fixtures   # regenerate firmware_shim/m7/fixtures/ (tests)

See firmware_shim/m7/firmware.py (sizes, stack), firmware_shim/m7/wcet.py (instruction
counts, recordings, windows) and firmware_shim/m7/latency.py (host wall clock).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def _firmware(args: argparse.Namespace) -> int:
    from firmware_shim.m7 import firmware

    try:
        res = firmware.build_firmware(Path(args.out) if args.out else firmware.DEFAULT_OUT)
    except firmware.FirmwareBuildError as e:
        print(f"firmware: {e}", file=sys.stderr)
        return 1
    print(firmware.summary(res))
    bad = {p: r.diagnostics for p, r in res.items() if r.diagnostics}
    if bad:
        print(f"firmware: the tools printed diagnostics: {bad}", file=sys.stderr)
        return 1
    print(f"  wrote {(Path(args.out) if args.out else firmware.DEFAULT_OUT) / 'size.json'}")
    return 0


def _wcet(args: argparse.Namespace) -> int:
    from firmware_shim.m7 import harness, wcet

    try:
        report = wcet.run_wcet(out_path=Path(args.out) if args.out else wcet.DEFAULT_OUT, force_record=args.rerecord)
    except (harness.M7HarnessError, wcet.WcetError) as e:
        print(f"wcet: {e}", file=sys.stderr)
        return 1
    print(wcet.summary(report))
    if not args.no_latency:
        from firmware_shim.m7 import latency

        lat = latency.run_latency(out_path=latency.DEFAULT_OUT)
        print(latency.summary(lat))
    return 0


def _latency(args: argparse.Namespace) -> int:
    from firmware_shim.m7 import latency

    lat = latency.run_latency(out_path=Path(args.out) if args.out else latency.DEFAULT_OUT, repeats=args.repeats)
    print(latency.summary(lat))
    return 0


def _fixtures(args: argparse.Namespace) -> int:
    from firmware_shim.m7 import wcet

    path = wcet.make_fixtures(force_record=args.rerecord)
    print(f"wrote {path} ({path.stat().st_size} bytes)")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m firmware_shim.build", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = p.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("firmware", help="cross build + sizes + stack -> out/firmware/size.json")
    f.add_argument("--out", default=None, help="output folder (default out/firmware)")
    f.set_defaults(func=_firmware)
    w = sub.add_parser("wcet", help="instruction counts on the emulated M7 -> out/wcet.json (+ latency)")
    w.add_argument("--out", default=None, help="output file (default out/wcet.json)")
    w.add_argument("--rerecord", action="store_true", help="record the scenarios again (ignore the cache)")
    w.add_argument("--no-latency", action="store_true", help="skip the host latency benchmark")
    w.set_defaults(func=_wcet)
    la = sub.add_parser("latency", help="host wall-clock benchmark of the replay -> out/latency.json")
    la.add_argument("--out", default=None)
    la.add_argument("--repeats", type=int, default=5)
    la.set_defaults(func=_latency)
    x = sub.add_parser("fixtures", help="regenerate the test fixtures (firmware_shim/m7/fixtures/)")
    x.add_argument("--rerecord", action="store_true")
    x.set_defaults(func=_fixtures)
    args = p.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    if str(REPO_ROOT) not in sys.path:
        sys.path.insert(0, str(REPO_ROOT))
    sys.exit(main())
