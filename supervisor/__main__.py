"""`python -m supervisor` == `redbot-hil supervisor` (same flags, same exit codes)."""
import sys

from supervisor.cli import main

if __name__ == "__main__":
    sys.exit(main())
