"""`python -m contour_net` is the `contour-net` command (setup.py's console script calls ``main``)."""
import sys

from .stop_signals import leaving_quietly_on_stop


def main() -> int:
    with leaving_quietly_on_stop():     # Ctrl-C while the command line imports: exit 0, no traceback
        from .cli import main as cli_main
    return cli_main()


if __name__ == '__main__':
    sys.exit(main())
