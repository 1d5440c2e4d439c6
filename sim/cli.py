"""The `bdq` command: codegen, sim, demo, sweep, bench.

Subcommands import what they need lazily so `bdq codegen` works without the cffi build.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_codegen(args: argparse.Namespace) -> int:
    from codegen import config, render
    cfg = config.load(args.config)
    files = render.render(cfg, args.precision)
    written = render.write(files, Path(args.out))
    print(f"bdq codegen: {len(written)} files -> {args.out} (config {Path(cfg.source).name}, "
          f"sha256 {cfg.hash()[:12]}, {args.precision})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="bdq", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("codegen", help="generate the C controller from a config")
    p.add_argument("--config", default=None, help="vehicle/controller TOML (default configs/paper.toml)")
    p.add_argument("--out", default="generated", help="output folder (default generated/)")
    p.add_argument("--precision", choices=("double", "float"), default="double",
                   help="default bdq_real (override at compile time with -DBDQ_REAL_IS_FLOAT)")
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


if __name__ == "__main__":
    sys.exit(main())
