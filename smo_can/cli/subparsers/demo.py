"""``smo-can demo``: the daemon on a virtual bus with a bundled logged drive, in real time.

Plays the bundled slow J-turn on snow (or ``--log``) into ``smo-can run``'s
loop over python-can's virtual interface with its recorded timing, prints a
live line of the estimates against the reference frames, then the error
summary, and writes the paper-style figure (reference vs estimated rear slip).
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from importlib import resources
from pathlib import Path
from typing import Any

import can
import numpy as np

from smo_can.can.codec import available_values_decoder
from smo_can.can.config import CanConfig
from smo_can.can.decoder import InputDecoder
from smo_can.can.schema import (
    BODY_SLIP_ANGLE,
    ESTIMATE_MESSAGE,
    ESTIMATE_VALID,
    FRICTION_UTILIZATION,
    LATERAL_VELOCITY,
    REAR_SLIP_ANGLE,
    REAR_SLIP_ANGLE_BOUND,
    ROAD_FRICTION,
    TRUST_MESSAGE,
    TRUST_SIGNALS,
)
from smo_can.cli.common import add_can_arguments, add_verb, rate_type, score_table
from smo_can.daemon.events import setup_logging
from smo_can.daemon.loop import DaemonSettings, load_configuration
from smo_can.exit_codes import DAEMON_EXITS, EXIT_CONFIG
from smo_can.io.logs import read_log
from smo_can.io.vehicle_toml import vehicle_beside
from smo_can.testing.harness import run_virtual, virtual_channel

BUNDLED_DRIVE = "slow_j_turn_snow"

DEMO_TAIL = 0.015
"""How long the daemon runs on after the log's last frame [s]: time for a tick to read the
last frames, and with the tick's own 10 ms less than the 4 periods of a 10 ms input after
which it is stale, so the final ``event=stopped`` line does not list every input as stale
only because the log ended (harness default: 0.3 s)."""

DEMO_SWITCH_INTERVAL = 0.0005
"""The GIL switch interval [s] while the demo runs (CPython's default is 5 ms). The demo's
player, capture and live line share the daemon's process, which a deployed daemon does not:
with the default the loop thread could wait for the GIL long enough to overrun a 10 ms tick
(docs/decisions/0004, 'DEMO_SWITCH_INTERVAL'). A machine busy with other work can still make
it overrun."""


def _number(value: float, form: str, unit: str = "") -> str:
    """``value`` in ``form`` with ``unit``, or ``--`` when not given (NaN)."""
    return "--" if value != value else format(value, form) + unit


def live_line(elapsed: float, speed: float, estimate: dict[str, float],
              trust: dict[str, float], reference: float) -> str:
    """The demo's live line: bus values (deg, m/s, -; NaN where not available), the reference
    rear slip [rad], the speed [m/s] (each NaN until its first frame and period are known:
    then ``--``)."""
    rear = estimate[REAR_SLIP_ANGLE.name]
    bound = trust.get(REAR_SLIP_ANGLE_BOUND.name, math.nan)
    friction = trust.get(ROAD_FRICTION.name, math.nan)
    use = trust.get(FRICTION_UTILIZATION.name, math.nan)
    return (f"t={elapsed:6.2f} s  u={_number(speed, '5.1f'):>5} m/s"
            f"  v={estimate[LATERAL_VELOCITY.name]:+6.2f} m/s"
            f"  beta={estimate[BODY_SLIP_ANGLE.name]:+6.2f} deg"
            f"  rear slip {rear:+6.2f} +- {_number(bound, '.2f')} deg"
            f" (ref {_number(math.degrees(reference), '+6.2f'):>6},"
            f" err {_number(rear - math.degrees(reference), '+5.2f'):>5})"
            f"  mu {_number(friction, '.2f')}  use {_number(100.0 * use, '.0f', '%')}"
            f"  valid={estimate[ESTIMATE_VALID]:.0f}")


class LivePrinter(can.Listener):
    """Prints the latest estimate and reference at most every ``interval`` seconds."""

    def __init__(self, config: CanConfig, interval: float = 0.5) -> None:
        self.decoder = InputDecoder(config)
        self.estimate = config.output_database.get_message_by_name(ESTIMATE_MESSAGE)
        estimate = config.output_messages[ESTIMATE_MESSAGE]
        self._estimate_key = (estimate.frame_id, estimate.extended)
        trust = config.output_messages.get(TRUST_MESSAGE)
        self._trust_key = None if trust is None else (trust.frame_id, trust.extended)
        """(ID, 29-bit flag) of SMO_Estimate and SMO_Trust: a frame's identity, as the
        decoder's (an input may have either one's ID number in the other format)."""
        self.trust = (None if trust is None
                      else config.output_database.get_message_by_name(trust.name))
        self._trust_names = tuple(s.name for s in TRUST_SIGNALS)
        self._decode_trust = (None if self.trust is None
                              else available_values_decoder(self.trust, self._trust_names))
        self.trust_values: dict[str, float] = {}
        """The latest SMO_Trust values (bus units, NaN where NotAvailable)."""
        self.interval = interval
        self._last = 0.0
        self._lock = threading.Lock()
        self._start = time.monotonic()

    def on_message_received(self, msg: can.Message) -> None:
        key = (msg.arbitration_id, msg.is_extended_id)
        decode_trust = self._decode_trust
        if decode_trust is not None and key == self._trust_key:
            self.trust_values = dict(zip(self._trust_names, decode_trust(bytes(msg.data)),
                                         strict=True))
            return
        if key != self._estimate_key:
            self.decoder.decode(msg.arbitration_id, msg.data, msg.timestamp, msg.is_extended_id,
                                msg.is_fd)
            return
        now = time.monotonic()
        with self._lock:
            if now - self._last < self.interval:
                return
            self._last = now
        e = {k: float(v) for k, v in  # type: ignore[arg-type]
             self.estimate.decode_simple(bytes(msg.data), decode_choices=False).items()}
        reference = self.decoder.reference().get("rear_slip_angle", math.nan)
        print(live_line(now - self._start, self.decoder.sample().vehicle_speed, e,
                        self.trust_values, reference), flush=True)


def _bundled(name: str) -> Path:
    return Path(str(resources.files("smo_can.data").joinpath("drives", name)))


def _run(args: argparse.Namespace) -> int:
    setup_logging()
    log = Path(args.log) if args.log else _bundled(f"{BUNDLED_DRIVE}.log")
    vehicle = vehicle_beside(log, args.vehicle)
    settings = DaemonSettings(config=args.config, vehicle=vehicle, interface="virtual",
                              channel=virtual_channel("smo-can-demo"), rate=args.rate,
                              health_interval=5.0)
    config, _ = load_configuration(settings)  # a ConfigError: exit 3 (cli.main)
    messages = list(read_log(log))
    if not messages:
        print(f"{log}: no frames", file=sys.stderr)
        return EXIT_CONFIG
    print(f"demo: playing {log.name} ({messages[-1].timestamp - messages[0].timestamp:.1f} s, "
          f"{len(messages)} frames) into the daemon on a virtual bus, vehicle {vehicle}")
    switch_interval = sys.getswitchinterval()
    sys.setswitchinterval(min(switch_interval, DEMO_SWITCH_INTERVAL))
    try:
        result = run_virtual(messages, settings, listeners=[LivePrinter(config)],
                             tail=DEMO_TAIL)
    finally:
        sys.setswitchinterval(switch_interval)
    if result.player_frames < len(messages):  # (Ctrl-C or SIGTERM stopped the daemon first)
        print(f"demo: stopped before the log ended, after {result.player_frames} of its "
              f"{len(messages)} frames")
    else:
        print(f"demo: the log ended, so the daemon stopped ({DEMO_TAIL:g} s after its last "
              "frame)")
    if result.score is not None:
        print(score_table([result.score]))
    if not args.no_figure:
        _figure(result.drive.time, result.drive.reference.get("rear_slip_angle"),
                result.estimates.columns["rear_slip_angle"], result.estimates.valid,
                Path(args.figure), reference_label(bundled=not args.log))
    return result.exit_code


def reference_label(*, bundled: bool) -> str:
    """The figure's name for the reference: the bundled drive is simulated (its reference
    frames carry the simulator's truth), another log's are what its reference sensor sent."""
    return "reference (simulator truth)" if bundled else "reference (the log's REF frames)"


def _figure(time_s: np.ndarray, reference: np.ndarray | None, estimate: np.ndarray,
            valid: np.ndarray, path: Path, label: str) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("demo: matplotlib is not installed (the 'plot' extra): no figure")
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    t = time_s - time_s[0]
    fig, ax = plt.subplots(figsize=(8, 3.6))
    if reference is not None:
        ax.plot(t, np.degrees(reference), "k", lw=2, label=label)
    ax.plot(t, np.where(valid > 0.5, np.degrees(estimate), np.nan), "C3",
            label="SMO estimate (daemon frames)")
    ax.set(xlabel="time [s]", ylabel="rear axle side slip angle [deg]",
           title="smo-can demo: live daemon on a virtual bus")
    ax.grid(True)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    print(f"demo: wrote {path}")


def add_subparser(subparsers: Any) -> None:
    """Register ``demo``."""
    parser = add_verb(subparsers, "demo", "run the daemon on a virtual bus with a drive", __doc__,
                      exits=DAEMON_EXITS)
    parser.add_argument("--log", help="CAN log to play (default: the bundled slow J-turn)")
    parser.add_argument("--vehicle", help="vehicle TOML (default: the one beside the log)")
    add_can_arguments(parser)
    parser.add_argument("--rate", type=rate_type, default=DaemonSettings().rate,
                        help="loop rate [Hz], 1 to 1000")
    parser.add_argument("--figure", default="out/demo_rear_slip.png",
                        help="where to write the figure of reference vs estimated rear slip")
    parser.add_argument("--no-figure", action="store_true",
                        help="do not write the figure (no matplotlib needed)")
    parser.set_defaults(func=_run)
