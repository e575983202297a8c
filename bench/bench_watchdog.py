"""The drive-side watchdog after ``kill -9`` of the drive node: how soon both emulated drives
stop applying torque on their own.

Per trial, on a loopback multicast bus of its own: ``drive_emulator --clock wall`` (the arm
on its own clock) and ``drive_node`` (internal SMC at 1 kHz SYNC, paced, the default
``watchdog.*``: master heartbeat every 10 ms, consumer timeout 50 ms, disable voltage),
configured and activated through its lifecycle services; 0.5 s into the run SIGKILL to
the drive node. This process is a member of the bus: the kernel receive times of the
master's heartbeats and of each drive's EMCY 0x8130 (heartbeat event; the drive reacts
and its current set-point is 0 in the same step), then each drive's statusword and torque
actual by SDO. *Reaction* = EMCY time - the master's last heartbeat (the consumer timeout
runs from it); also from the kill. Goal (issue 18): every trial within the consumer
timeout + one SYNC period.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import canopen
import common
from bench_drive import Ros

from arm2dof_control.drive import cia402
from arm2dof_control.drive.canopen.bus import UDP_MULTICAST, connect, open_bus, private_channel
from arm2dof_control.drive.cia402 import OBJECTS, State
from arm2dof_control.drive.eds import eds_path
from arm2dof_control.drive.watchdog import EMCY_HEARTBEAT, WatchdogConfig

BENCH = "watchdog"
WD = WatchdogConfig()
SYNC_PERIOD = 1e-3
IDS = (1, 2)


class Witness:
    """The master's heartbeat times and the drives' EMCY 0x8130 times (s, kernel receive
    time), and SDO reads, from a member of the bus."""

    def __init__(self, channel: str) -> None:
        self.network = canopen.Network(open_bus(UDP_MULTICAST, channel, 1_000_000))
        connect(self.network)
        self.heartbeat = 0.0
        self.emcy: dict[int, float] = {}
        self._lock = threading.Lock()
        self.network.subscribe(WD.heartbeat_cob_id, self._on_heartbeat)
        self.nodes = {i: self.network.add_node(i, eds_path()) for i in IDS}
        for i in IDS:
            self.network.subscribe(0x80 + i, self._emcy(i))

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self._lock:
            self.heartbeat = timestamp

    def _emcy(self, node_id: int):  # type: ignore[no-untyped-def]
        def cb(can_id: int, data: bytearray, timestamp: float) -> None:
            if int.from_bytes(data[:2], "little") == EMCY_HEARTBEAT:
                with self._lock:
                    self.emcy.setdefault(node_id, timestamp)

        return cb

    def read(self, node_id: int) -> tuple[State, int]:
        """(state, torque actual per mille) by SDO."""
        sdo = self.nodes[node_id].sdo
        sw = int(sdo[OBJECTS["statusword"].index].raw)
        return cia402.decode_state(sw), int(sdo[OBJECTS["torque_actual"].index].raw)

    def close(self) -> None:
        self.network.disconnect()


def trial(k: int, domain: int, tmp: Path, ros: Ros, rt: int) -> dict[str, object]:
    """One kill -9 trial; its measured figures."""
    d = tmp / f"trial{k}"
    d.mkdir(parents=True)
    env = common.ros_env(domain, d)
    channel = private_channel(k)
    out: dict[str, object] = {"trial": k}
    with common.drive_chain(d, env, channel, rt) as chain:
        drive = chain.drive
        witness = Witness(channel)
        try:
            ros.transition("configure")
            ros.transition("activate")
            ros.spin_for(0.5)
            out["drive_fault_before_kill"] = "error path" in drive.output()
            t_kill = time.time()
            os.kill(drive.pid, signal.SIGKILL)
            ros.spin_for(1.0)
            last = witness.heartbeat
            out["reaction_ms"] = {
                i: (witness.emcy[i] - last) * 1e3 if i in witness.emcy else None for i in IDS
            }
            out["from_kill_ms"] = {
                i: (witness.emcy[i] - t_kill) * 1e3 if i in witness.emcy else None for i in IDS
            }
            out["after"] = {
                i: [s.value if isinstance(s, State) else s for s in witness.read(i)] for i in IDS
            }
        finally:
            witness.close()
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the trials; write bench/results/watchdog.json."""
    ap = common.parser(__doc__.splitlines()[0])
    ap.add_argument(
        "--domain",
        type=int,
        default=None,
        help="first of the two ROS domain ids used in turn (a killed node's DDS participant "
        "outlives it for a while: the next trial's lifecycle calls could reach it)",
    )
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument(
        "--rt-priority",
        type=int,
        default=50,
        help="SCHED_FIFO priority of the emulator, as a drive's own deterministic timing "
        "(0: the default scheduler)",
    )
    args = ap.parse_args(argv)
    domain = common.domain_base(BENCH, args.quick, args.domain)
    n = 2 if args.quick else args.trials
    bound = WD.consumer_timeout_ms + SYNC_PERIOD * 1e3
    load0 = os.getloadavg()
    trials = []
    with common.temp_dir("bench_watchdog_") as tmp:
        for k in range(n):
            ros = Ros(domain + k % 2)
            try:
                trials.append(trial(k, domain + k % 2, tmp, ros, args.rt_priority))
            except (RuntimeError, TimeoutError) as exc:  # a loaded machine: say so
                trials.append({"trial": k, "error": str(exc)})
            finally:
                ros.close()
            print(f"trial {k}: {trials[-1]}", flush=True)

    def ok(t: dict[str, object]) -> bool:
        if "error" in t:
            return False
        react = t["reaction_ms"]
        after = t["after"]
        assert isinstance(react, dict) and isinstance(after, dict)
        stopped = all(a[0] != State.OPERATION_ENABLED.value and a[1] == 0 for a in after.values())
        return stopped and all(r is not None and r <= bound for r in react.values())

    reacts = [
        r
        for t in trials
        if "error" not in t
        for r in t["reaction_ms"].values()  # type: ignore[attr-defined]
        if r is not None
    ]
    figures = [
        common.Figure(
            "trials with both drives stopped within consumer timeout + one SYNC period",
            float(sum(ok(t) for t in trials)),
            f"of {n}",
            None,
            common.goal(f"value >= {n}"),
            note=f"bound {bound:g} ms from the master's last heartbeat",
        ),
        common.Figure("reaction max", max(reacts) if reacts else None, "ms"),
        common.Figure("reaction mean", sum(reacts) / len(reacts) if reacts else None, "ms"),
        common.Figure("reaction min", min(reacts) if reacts else None, "ms"),
    ]
    extra = {
        "consumer_timeout_ms": WD.consumer_timeout_ms,
        "heartbeat_ms": WD.heartbeat_ms,
        "emulator_rt_priority": args.rt_priority,
        "load_avg_before_after": (load0, os.getloadavg()),
        "trials": trials,
    }
    common.write_results(BENCH, figures, args.out, quick=args.quick, extra=extra)
    return 0


if __name__ == "__main__":
    sys.exit(main())
