"""``fpca-robot scan``: the servos on a port (IDs, models, firmware, limits, errors)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from fpca_robot.cli.common import baud_rate, warnings_as_lines

__all__ = ["register", "run_scan"]

_SCAN_EPILOG = """\
examples:
  fpca-robot scan --port /dev/ttyUSB0                 servos at 2 Mbps (the OP3's rate)
  fpca-robot scan --port /dev/ttyUSB0 --baud 57600    factory-default servos
  fpca-robot scan --port /dev/pts/3 --json            the emulator of 'fpca-robot mock-bus'
"""


def run_scan(args: argparse.Namespace) -> int:
    """List the servos on a port."""
    from hw.bus import ADDR, DynamixelBus, describe_hardware_error
    from hw.errors import BusTimeoutError
    from hw.units import CENTER_TICK, rad_per_tick

    rows: list[dict[str, Any]] = []
    with warnings_as_lines("scan"), DynamixelBus(args.port, baud=args.baud,
                                                  torque_off_on_close=False) as bus:
        found = bus.scan()
        if not found:
            raise BusTimeoutError(f"no servo answers on {args.port} at {args.baud} bps (check "
                                  "power, wiring and the baud rate)")
        for info in found:
            sid = info.servo_id
            lo, hi = bus.read(sid, ADDR["min_position"], 4), bus.read(sid, ADDR["max_position"], 4)
            hw_err = bus.read(sid, ADDR["hardware_error"], 1)
            rows.append({
                "id": sid, "model": info.model, "model_number": info.model_number,
                "firmware": info.firmware,
                "min_position_ticks": lo, "max_position_ticks": hi,
                "min_position_rad": round((lo - CENTER_TICK) * rad_per_tick(), 4),
                "max_position_rad": round((hi - CENTER_TICK) * rad_per_tick(), 4),
                "torque": bool(bus.read(sid, ADDR["torque_enable"], 1)),
                "operating_mode": bus.read(sid, ADDR["operating_mode"], 1),
                "return_delay_us": 2 * bus.read(sid, ADDR["return_delay"], 1),
                "hardware_error": hw_err,
                "hardware_error_text": describe_hardware_error(hw_err) if hw_err else "",
            })
    if args.json:
        print(json.dumps({"port": args.port, "baud": args.baud, "servos": rows}, indent=2))
        return 0
    print(f"{len(rows)} servo(s) on {args.port} at {args.baud} bps")
    print(f"{'id':>3}  {'model':<11} {'fw':>3}  {'limits [rad]':<17} {'torque':<6} "
          f"{'mode':>4} {'rdt':>5}  hardware error")
    for r in rows:
        limits = f"[{r['min_position_rad']:+.3f}, {r['max_position_rad']:+.3f}]"
        print(f"{r['id']:>3}  {r['model']:<11} {r['firmware']:>3}  {limits:<17} "
              f"{'on' if r['torque'] else 'off':<6} {r['operating_mode']:>4} "
              f"{r['return_delay_us']:>3}us  {r['hardware_error_text'] or '-'}")
    return 0


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``scan`` subcommand."""
    scan = subparsers.add_parser(
        "scan", help="list the Dynamixel servos on a port",
        description="Ping every ID on a Protocol 2.0 bus (broadcast) and list each servo's "
        "model, firmware, position limits, torque, operating mode, Return Delay Time and "
        "hardware error status. Nothing is written to the servos.",
        epilog=_SCAN_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    scan.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyUSB0")
    scan.add_argument("--baud", type=baud_rate, default=2_000_000,
                      help="line rate [bit/s] (default: %(default)s)")
    scan.add_argument("--json", action="store_true", help="print JSON instead of a table")
    scan.set_defaults(func=run_scan)
