"""`python -m controller` == `redbot-hil controller` (same flags, same exit codes)."""
import sys

from redbot_hil.cli import main

if __name__ == "__main__":
    sys.exit(main(["controller", *sys.argv[1:]]))
