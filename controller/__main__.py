"""`python -m controller` == `redbot-hil controller` (same flags, same exit codes).

Builds a parser with only this package's subcommands, so the role starts even while another
package's CLI module is broken or missing.
"""
import sys

from common.roleargs import subcommands_main
from controller import cli

sys.exit(subcommands_main(cli.register, ["controller", *sys.argv[1:]]))
