"""`python -m contour_net` is the `contour-net` command."""
import sys

from .cli import main

sys.exit(main())
