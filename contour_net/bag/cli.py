"""``contour-net bag record | play | info | recover`` (also ``python -m contour_net.bag``): rosbag2's verbs and flags."""
from __future__ import annotations

import argparse
import sys

from contour_net.bag.play import DISCOVERY_WAIT_S
from contour_net.cli.args import non_negative_int as _size
from contour_net.cli.args import non_negative_seconds as _seconds


def add_bag_verbs(parser: argparse.ArgumentParser) -> None:
    verbs = parser.add_subparsers(dest='bag_verb', metavar='BAG_VERB')
    verbs.required = True

    p = verbs.add_parser('record', help='record topics into a new MCAP bag folder (Ctrl-C finishes it)')
    p.add_argument('-o', '--output', metavar='PATH',
                   help='bag folder to create (default: rosbag2_YYYY_MM_DD-HH_MM_SS, as ros2 bag names it)')
    p.add_argument('--topics', nargs='+', metavar='T', help='topics to record')
    p.add_argument('--all', action='store_true', help='every topic (except /rosout, /parameter_events, hidden ones)')
    p.add_argument('--regex', metavar='RE', help='topics matching this regular expression')
    p.add_argument('--exclude-regex', metavar='RE', help='leave out topics matching this')
    p.add_argument('--include-hidden-topics', action='store_true',
                   help='let --all and --regex take hidden topics too (a name part starting with _)')
    p.add_argument('--max-bag-size', type=_size, default=0, metavar='BYTES', help='split files at this size (0: never)')
    p.add_argument('--max-bag-duration', type=_seconds, default=0.0, metavar='S',
                   help='split files after this long (0: never)')
    p.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd', help='chunk compression')
    p.add_argument('--flush-interval', type=float, default=1.0, metavar='S',
                   help='write a chunk at least this often; a crash loses at most this much (default 1 s)')
    p.set_defaults(bag_func='record')

    p = verbs.add_parser('play', help='publish a bag with its recorded timing')
    p.add_argument('path', help='bag folder or .mcap file')
    p.add_argument('--rate', type=float, default=1.0, help='playback speed factor (default 1)')
    p.add_argument('--loop', action='store_true', help='start again at the end')
    p.add_argument('--start-offset', type=_seconds, default=0.0, metavar='S', help='skip the first S seconds')
    p.add_argument('--topics', nargs='+', metavar='T', help='play only these topics')
    p.add_argument('--remap', nargs='+', metavar='FROM:=TO', help='publish a topic under another name')
    p.add_argument('--clock', type=float, nargs='?', const=40.0, default=None, metavar='HZ',
                   help='publish /clock from the bag time (default 40 Hz)')
    p.add_argument('--delay', type=_seconds, default=0.0, metavar='S', help='wait before playing')
    p.add_argument('--wait-for-subscribers', type=_seconds, default=DISCOVERY_WAIT_S, metavar='S',
                   help='first wait up to S seconds until every played topic has a subscriber, so subscribers '
                        'that already run get every message (default %(default)g; 0: start at once, as '
                        'ros2 bag play does)')
    p.add_argument('--wait-for-all-acked', type=_seconds, default=2000.0, metavar='MS',
                   help='at the end, wait up to MS milliseconds until the subscribers of reliable topics have '
                        'acknowledged every message (0: no limit; default 2000)')
    p.set_defaults(bag_func='play')

    p = verbs.add_parser('info', help='duration, start, end, size and per topic type, count and rate')
    p.add_argument('path', help='bag folder or .mcap file')
    p.set_defaults(bag_func='info')

    p = verbs.add_parser('recover', help='copy every complete chunk of a truncated bag into a new one')
    p.add_argument('input', help='damaged bag folder or .mcap file')
    p.add_argument('output', help='new bag folder')
    p.set_defaults(bag_func='recover')


def run(args) -> int:
    if args.bag_func == 'record':
        from contour_net.bag.record import main_record
        return main_record(args)
    if args.bag_func == 'play':
        from contour_net.bag.play import main_play
        return main_play(args)
    from contour_net.bag.info import main_info, main_recover
    return main_info(args) if args.bag_func == 'info' else main_recover(args)


def main(argv=None) -> int:
    """Arguments after ``--ros-args`` (the supervisor's node name and namespace) go to rclpy."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    argv = argv[:len(argv) - len(ros_args)]
    parser = argparse.ArgumentParser(prog='contour-net bag', description=__doc__.splitlines()[0])
    add_bag_verbs(parser)
    args = parser.parse_args(argv)
    args.ros_args = ros_args
    return run(args)


if __name__ == '__main__':
    sys.exit(main())
