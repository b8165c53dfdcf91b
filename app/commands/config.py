"""``sglafollow config``: print the default follow configuration, or check a configuration file.

- ``sglafollow config --defaults`` prints the full default configuration as annotated TOML (unit,
  allowed range and meaning of every key) that loads back unchanged.
- ``sglafollow config --check FILE`` validates a TOML or YAML file and prints the effective
  configuration (defaults filled in; changed keys note their default). Any problem exits with status 2
  and names the file, key and value.
"""
from __future__ import annotations

import argparse

from control.config import ControlConfig
from control.config_io import config_to_toml, load_config


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "config",
        help="print the default follow configuration or check a configuration file",
        description="Print the default follow configuration (TOML) or validate a TOML/YAML configuration file.",
    )
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--defaults", action="store_true", help="print the full default configuration as TOML")
    group.add_argument("--check", metavar="FILE", help="validate FILE (.toml, .yaml, .yml) and print the effective configuration")
    parser.add_argument("--plain", action="store_true", help="omit the explanatory comments")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.defaults:
        print(config_to_toml(ControlConfig(), annotate=not args.plain), end="")
        return 0
    cfg = load_config(args.check)
    print(f"# {args.check}: configuration is valid; effective configuration follows")
    print(config_to_toml(cfg, annotate=not args.plain), end="")
    return 0
