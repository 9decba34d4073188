"""`python -m plant`: the plant role (plant/cli.py)."""
import sys

from plant.cli import main

sys.exit(main())
