"""``contour-net calibrate-contact``: a flexible shaft's calibration, measured on the antenna."""
from __future__ import annotations

import sys


def cmd_calibrate_contact(args) -> int:
    """Touch a post at a known distance and write the shaft's calibration (contact_node's
    ``contact_calibration``); torque is off on every servo whenever it ends."""
    from contour_net.hardware.contact_calibration import NoPost, PostRoutine, calibrate_on_post
    from contour_net.hardware.dynamixel import DynamixelAntenna, DynamixelError, MountError, ServoMount

    try:
        mounts = [ServoMount(i, z, d) for i, z, d in zip(args.ids, args.zero_offsets, args.directions)]
        routine = PostRoutine(touches=args.touches)
    except (MountError, ValueError) as exc:
        print(f'contour-net calibrate-contact: {exc}', file=sys.stderr)
        return 2
    if len(mounts) != 2 or len(args.zero_offsets) != 2 or len(args.directions) != 2:
        print('contour-net calibrate-contact: one antenna: two ids, zero offsets and directions', file=sys.stderr)
        return 2
    driver = DynamixelAntenna(args.port, args.baud_rate, mounts, patience_s=0.5)
    try:
        driver.open()
        if not driver.reports_current:
            print('contour-net calibrate-contact: the servos report load, not motor current: a flexible shaft '
                  'cannot be sensed with them', file=sys.stderr)
            return 2
        driver.configure()
        for mount in mounts:
            driver.set_torque(mount.servo_id, True)
        calibration = calibrate_on_post(driver, args.distance, args.antenna_length, routine,
                                        progress=lambda text: print(text, flush=True))
        calibration.write(args.output)
    except (DynamixelError, NoPost, RuntimeError, ValueError) as exc:
        print(f'contour-net calibrate-contact: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('contour-net calibrate-contact: stopped; no calibration written', file=sys.stderr)
        return 0
    finally:
        if driver.is_open:
            driver.torque_off_all()
            driver.close()
    print(f'k = {calibration.current_per_radian:.4g} A per rad at unit distance ({calibration.source}); '
          f'written to {args.output}')
    return 0


def add_verbs(verbs) -> None:
    p = verbs.add_parser('calibrate-contact',
                         help='calibrate a flexible shaft for contact distances: touches of a post at a known distance')
    p.add_argument('--port', required=True, help='the servo bus, e.g. /dev/ttyUSB0 (or the emulator\'s link)')
    p.add_argument('--distance', type=float, required=True,
                   help='where the post meets the shaft, from its base, in the model\'s length units')
    p.add_argument('--baud-rate', type=int, default=1_000_000)
    p.add_argument('--ids', type=int, nargs=2, default=[1, 2], help='alpha\'s and beta\'s servo ids')
    p.add_argument('--zero-offsets', type=int, nargs=2, default=[2048, 1024],
                   help='Present Position at joint angle 0, per servo')
    p.add_argument('--directions', type=int, nargs=2, default=[1, -1], help='+1 or -1 per servo')
    p.add_argument('--antenna-length', type=float, default=38.0, help='base to tip, in the model\'s units')
    p.add_argument('--touches', type=int, default=10)
    p.add_argument('--output', default='contact_calibration.yaml', help='the calibration file to write')
    p.set_defaults(func=cmd_calibrate_contact)
