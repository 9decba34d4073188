"""`python -m controller` == `redbot-hil controller` (same flags, same exit codes).

Builds a parser with only this package's subcommands, so the role starts even while another
package's CLI module is broken or missing.
"""
import argparse
import sys

from common.config import ConfigError
from controller import cli
from redbot_hil.cli import UsageError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="redbot-hil")
    cli.register(parser.add_subparsers(dest="command", required=True, metavar="COMMAND"))
    args = parser.parse_args(["controller", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args) or 0)
    except (UsageError, ConfigError) as e:
        print(f"redbot-hil controller: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
