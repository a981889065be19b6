"""`python -m contour_net.bag` is `contour-net bag` (the supervisor runs the recorder this way)."""
import sys

from contour_net.stop_signals import leaving_quietly_on_stop

with leaving_quietly_on_stop():      # a stop while it imports: exit 0, no traceback
    from contour_net.bag.cli import main

sys.exit(main())
