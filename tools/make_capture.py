"""A simulated capture of your car's bus, from your mapping: to try ``inspect``, ``replay``
and the daemon before a real capture exists (not a test).

A library maneuver's drive (``smo-can simulate``'s) is encoded in the car's own layout by
the mapping ``--config`` (its DBC, signs, scales, counters and checksums), each mapped
message at its ``--period`` (or the mapping's / the DBC's; mapped wheel speeds are u -+ r t / 2
with t the ``--track-width``), beside the car's rear wheel speeds in their own message
(``--wheels``, an unmapped message: ``inspect`` finds them) and ``--filler`` other messages
of the DBC with random payloads, as a powertrain bus carries them
(``smo_can.testing.capture``). Beside the capture go the drive's CSV (its truth, to score
against) and the vehicle TOML to run with: the drive is the library car's, not yours, so
inspect, replay and score it with that TOML. None of the three replaces an input (the
mapping, its DBC) or a TOML that is not this maneuver's vehicle (your own one, named like
the capture): exit 3 before any work.

  python tools/make_capture.py suv_track_laps_dry --config dbc/examples/toyota_new_mc_pt.toml \\
      --period KINEMATICS=0.0125 --period STEER_ANGLE_SENSOR=0.0125 --period SPEED=0.025 \\
      --wheels WHEEL_SPEEDS,WHEEL_SPEED_RL,WHEEL_SPEED_RR --filler 14 -o capture.log

writes capture.log (candump -L; any python-can format by its suffix), capture.csv and
capture.toml. ``--duration SECONDS`` makes a lapping drive that long (smo-can simulate's).
Exit 0 written, 2 usage, 3 a bad file or name.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import sys
from pathlib import Path

from smo_can.can.config import CanConfig, load_can_config
from smo_can.can.draft import DIMENSIONS, unit_scale
from smo_can.can.drive_log import uncarried_inputs
from smo_can.can.input_encoder import InputEncoder
from smo_can.cli.common import atomic_output, check_outputs, check_replaceable, seed_type
from smo_can.cli.subparsers.simulate import duration_type
from smo_can.errors import ConfigError
from smo_can.exit_codes import EXIT_CONFIG, EXIT_OK
from smo_can.io.drive_csv import write_drive_csv
from smo_can.io.logs import beside, check_fd_log
from smo_can.io.vehicle_toml import vehicle_config_to_toml
from smo_can.sim.maneuvers import MANEUVERS, check_duration, make_drive, vehicle_config_for
from smo_can.testing.capture import Traffic, WheelSpeeds, bus_frames, with_periods, write_capture


def _period(text: str) -> tuple[str, float]:
    """``MESSAGE=SECONDS`` -> (message, period [s])."""
    name, _, value = text.partition("=")
    try:
        period = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected MESSAGE=SECONDS") from None
    if not name or not 0.0 < period <= 10.0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected MESSAGE=SECONDS, 0 < s <= 10")
    return name, period


def _wheels(text: str) -> WheelSpeeds:
    """``MESSAGE,REAR_LEFT,REAR_RIGHT`` -> where the car sends its rear wheel speeds."""
    parts = text.split(",")
    if len(parts) != 3 or not all(parts):
        raise argparse.ArgumentTypeError(f"{text!r}: expected MESSAGE,REAR_LEFT,REAR_RIGHT")
    message, rear_left, rear_right = parts
    return WheelSpeeds(message, rear_left, rear_right)


def _track_width(text: str) -> float:
    """A track width [m] between 0.5 and 3."""
    try:
        width = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a track width in m") from None
    if not 0.5 <= width <= 3.0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a track width of 0.5-3 m")
    return width


def _with_flag(text: str) -> str:
    """A config error about a missing period, with the option that gives one here."""
    if "no GenMsgCycleTime and no period" in text:  # (InputEncoder.periods)
        return text + " (here: --period MESSAGE=SECONDS)"
    return text


def main(argv: list[str] | None = None) -> int:
    """Write the capture, the drive CSV and the vehicle TOML; the exit status."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("maneuver", choices=sorted(MANEUVERS), metavar="MANEUVER",
                        help="a library maneuver (smo-can simulate --help lists them)")
    parser.add_argument("--config", required=True, help="your CAN mapping (TOML)")
    parser.add_argument("-o", "--output", default="capture.log",
                        help="the capture (default capture.log); .csv and .toml beside it")
    parser.add_argument("--period", type=_period, action="append", default=[],
                        metavar="MESSAGE=SECONDS", help="how the car sends a mapped message")
    parser.add_argument("--wheels", type=_wheels, metavar="MESSAGE,REAR_LEFT,REAR_RIGHT",
                        help="the DBC message and signals of the rear wheel speeds (in their "
                             "DBC unit: km/h, m/s or mph; km/h where it has none)")
    parser.add_argument("--track-width", type=_track_width, default=1.6, metavar="M",
                        help="the track [m] of the wheel speeds, mapped or --wheels: u -+ r t / 2 "
                             "(default 1.6)")
    parser.add_argument("--filler", type=int, default=0, metavar="N",
                        help="other messages of the DBC with random payloads (default 0)")
    parser.add_argument("--seed", type=seed_type, default=1, help="the drive's noise seed (>= 0)")
    parser.add_argument("--duration", type=duration_type, default=None, metavar="SECONDS",
                        help="a lapping drive this long (as smo-can simulate --duration: a "
                             "minute as a first capture, an hour as a test day)")
    args = parser.parse_args(argv)
    if args.duration is not None:
        try:
            check_duration(args.maneuver, args.duration)
        except ValueError as exc:
            parser.error(f"--duration: {exc}")
    output = Path(args.output)
    if output in (beside(output, ".csv"), beside(output, ".toml")):
        print(f"make_capture: {output}: the truth CSV and the vehicle TOML are written beside "
              "the capture with those suffixes; name the capture .log, .asc or .blf",
              file=sys.stderr)
        return EXIT_CONFIG
    vehicle = vehicle_config_to_toml(vehicle_config_for(args.maneuver))
    try:
        truth = with_periods(args.config, _mapped_periods(args.config, dict(args.period)))
        check_outputs([output, beside(output, ".csv"), beside(output, ".toml")],
                      [args.config, truth.dbc_path])
        if args.wheels is not None:
            args.wheels = _check_wheels(truth, args.wheels)
        InputEncoder(truth).periods()  # (a period missing: refused before the drive is made)
        check_replaceable(beside(output, ".toml"), vehicle, "this maneuver's vehicle TOML",
                          "name the capture otherwise (-o), its .csv and .toml go beside it")
        drive = make_drive(args.maneuver, args.seed, args.duration)
        frames = bus_frames(drive, truth, Traffic(args.wheels, max(0, args.filler), 0.025,
                                                  args.track_width),
                            seed=args.seed)
        fd = list(truth.fd_messages) or (
            ["the DBC's other messages"] if any(m.is_fd for m in frames) else [])
        if fd:
            check_fd_log(output, ", ".join(fd))
    except (ConfigError, KeyError, OSError, ValueError) as exc:
        print(f"make_capture: {_with_flag(str(exc))}", file=sys.stderr)
        return EXIT_CONFIG
    except OverflowError as exc:  # a signal too narrow for the drive (a range of [0|0])
        if args.wheels is None:
            print(f"make_capture: {str(exc).rstrip('.')}: a mapped signal whose DBC range says "
                  "nothing cannot carry the drive's values", file=sys.stderr)
        else:
            print(f"make_capture: --wheels {args.wheels.message}: {str(exc).rstrip('.')}: its "
                  "signals cannot carry the drive's wheel speeds (km/h); are they this car's "
                  "wheel speeds?", file=sys.stderr)
        return EXIT_CONFIG
    try:
        write_capture(frames, output)
        write_drive_csv(drive, beside(output, ".csv"))
        with atomic_output(beside(output, ".toml")) as temporary:
            temporary.write_text(vehicle, encoding="utf-8")
    except OSError as exc:  # (OutputError too: it names the file)
        print(f"make_capture: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    for warning in uncarried_inputs(drive, truth, args.track_width):
        print(f"make_capture: warning: {warning}", file=sys.stderr)
    print(f"{output}: {len(frames)} frames of {args.maneuver} (seed {args.seed}, "
          f"{drive.time[-1] - drive.time[0]:.0f} s); "
          f"{beside(output, '.csv')}: its truth; {beside(output, '.toml')}: the vehicle")
    return EXIT_OK


def _check_wheels(truth: CanConfig, wheels: WheelSpeeds) -> WheelSpeeds:
    """--wheels names a message of the DBC and two of its signals (a misspelt one was left
    at 0: half the speed, and a false finding of inspect's) in a speed's unit, which the
    wheels are written in (a Ford's rad/s were written as km/h: a newcomer's inspect then
    said 'no rear wheel speeds' beside a wheel check it had not judged)."""
    where = f"--wheels {wheels.message},{wheels.rear_left},{wheels.rear_right}"
    try:
        message = truth.database.get_message_by_name(wheels.message)
    except KeyError:
        names = sorted(m.name for m in truth.database.messages)
        close = difflib.get_close_matches(wheels.message, names, n=3, cutoff=0.5)
        raise ConfigError(f"{where}: the DBC has no message {wheels.message!r}"
                          + (f"; did you mean {', '.join(close)}?" if close else "")) from None
    names = [s.name for s in message.signals]
    scales = set()
    for signal in (wheels.rear_left, wheels.rear_right):
        if signal not in names:
            raise ConfigError(f"{where}: message {wheels.message} has no signal {signal!r}; it "
                              f"has: {', '.join(names)}")
        unit = (message.get_signal_by_name(signal).unit or "").strip()
        scale = unit_scale(message.get_signal_by_name(signal))
        if unit and scale not in DIMENSIONS["vehicle_speed"]:
            raise ConfigError(f"{where}: {signal} is in {unit}, not a speed (km/h, m/s or mph): "
                              "an angular wheel speed needs the tire's radius, which smo-can "
                              "does not take; leave --wheels out, or name speed signals")
        scales.add(3.6 if scale is None else 1.0 / scale)  # (no unit: km/h, as most cars)
    return dataclasses.replace(wheels, scale=scales.pop()) if len(scales) == 1 else wheels


def _mapped_periods(mapping: str, periods: dict[str, float]) -> dict[str, float]:
    """``periods``, each of a message ``mapping`` maps (else a ConfigError naming the option,
    not the mapping: the name came from the command line)."""
    if not periods:
        return periods
    mapped = sorted(load_can_config(mapping).messages)
    for name in periods:
        if name not in mapped:
            close = difflib.get_close_matches(name, mapped, n=3, cutoff=0.5)
            raise ConfigError(f"--period {name}=...: {mapping} maps no message {name!r}"
                              + (f"; did you mean {', '.join(close)}?" if close else "")
                              + f" (it maps {', '.join(mapped)})")
    return periods


if __name__ == "__main__":
    sys.exit(main())
