"""`python -m bus bridge|record|replay|dump ...` (bus/cli.py)."""
import sys

from bus.cli import main

sys.exit(main())
