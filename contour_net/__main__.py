"""`python -m contour_net` is the `contour-net` command (setup.py's console script calls ``main``)."""
import sys

from contour_net.stop_signals import leave_quietly_on_stop, restore_handlers


def main() -> int:
    previous = leave_quietly_on_stop()   # Ctrl-C while the command line starts: exit 0, no traceback
    from contour_net.cli.main import main as cli_main
    # Once parsed, a verb gets Python's Ctrl-C back (a long job ends the way it expects), but for
    # `up`, which keeps the quiet exit until its supervisor takes the signals (no gap between).
    return cli_main(started=lambda: restore_handlers(previous))


if __name__ == '__main__':
    sys.exit(main())
