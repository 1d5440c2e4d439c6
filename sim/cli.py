"""The `bdq` command: codegen, sim, demo, sweep, bench.

Subcommands import what they need lazily so `bdq codegen` works without the cffi build.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path


def _cmd_codegen(args: argparse.Namespace) -> int:
    from codegen import config, render

    check_out_dir(args.out)
    cfg = config.load(args.config)
    files = render.render(cfg, args.precision)
    written = render.write(files, Path(args.out))
    print(
        f"bdq codegen: {len(written)} files -> {args.out} (config {Path(cfg.source).name}, "
        f"sha256 {cfg.hash()[:12]}, {args.precision})"
    )
    return 0


class UsageError(ValueError):
    """A bad command-line argument, found before anything runs or is written (exit code 2)."""


def check_out_dir(path: str | Path, arg: str = "--out") -> Path:
    """The output folder can be made and written: checked before a run, never creating it."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise UsageError(f"{arg}: {p} exists and is not a directory")
        if not os.access(p, os.W_OK | os.X_OK):
            raise UsageError(f"{arg}: {p} is not writable")
        return p
    parent = p.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise UsageError(f"{arg}: cannot create {p}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{arg}: cannot create {p}: {parent} is not writable")
    return p


_MAVLINK_SCHEMES = ("udp", "udpin", "udpout", "udpbcast", "tcp", "tcpin")
_HOST = re.compile(
    r"^(?:[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?)(?:\.[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$"
)


def check_mavlink(url: str, arg: str = "--mavlink") -> str:
    """SCHEME:HOST:PORT (scheme one of udp, udpin, udpout, udpbcast, tcp, tcpin) or an existing
    serial device; checked by syntax only (no name lookup, no network)."""
    if url.startswith("/dev/"):
        if not Path(url).exists():
            raise UsageError(f"{arg}: serial device {url} does not exist")
        return url
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in _MAVLINK_SCHEMES:
        raise UsageError(
            f"{arg}: {url!r} is not SCHEME:HOST:PORT with SCHEME one of "
            f"{', '.join(_MAVLINK_SCHEMES)} (e.g. udp:127.0.0.1:14550)"
        )
    _, host, port = parts
    if not host or not _HOST.match(host):
        raise UsageError(f"{arg}: {url!r}: bad host {host!r}")
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise UsageError(f"{arg}: {url!r}: port {port!r} is not an integer in [1, 65535]")
    return url


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="bdq", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("codegen", help="generate the C controller from a config")
    p.add_argument("--config", default=None, help="vehicle/controller TOML (default configs/paper.toml)")
    p.add_argument("--out", default="generated", help="output folder (default generated/)")
    p.add_argument(
        "--precision",
        choices=("double", "float"),
        default="double",
        help="default bdq_real (override at compile time with -DBDQ_REAL_IS_FLOAT)",
    )
    p.set_defaults(func=_cmd_codegen)

    _add_optional(sub)
    return ap


def _add_optional(sub) -> None:
    """Subcommands of the simulation, demo and benchmark (registered by their modules)."""
    for mod_name in ("sim.run", "sim.demo", "sim.sweep.cli", "bench.cli"):
        try:
            mod = __import__(mod_name, fromlist=["register"])
        except ModuleNotFoundError as e:
            if e.name and e.name.startswith(mod_name.split(".")[0] + "."):
                continue  # not built yet
            raise
        mod.register(sub)


def main(argv: list[str] | None = None) -> int:
    from codegen.config import ConfigError

    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as e:
        print(f"bdq {args.command}: config error: {e}", file=sys.stderr)
        return 2
    except UsageError as e:
        print(f"bdq {args.command}: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
