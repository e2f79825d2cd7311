"""Command line of the mock UR controller: ``python -m mocks [options]``.

Prints exactly one line naming its ports once every server listens (and flushes stdout), e.g.
``urtraj mock ready host=127.0.0.1 rtde=30004 dashboard=29999 script=30001,30002,30003
modbus=502 controller=cb3``. Exits 0 on SIGINT/SIGTERM or after ``--duration-s`` once the
recording is finalized. Fault injection for tests: SIGUSR1 emulates a controller restart
(every client socket cut, the ports closed for 1 s), SIGHUP a network drop (sockets cut,
ports open), SIGUSR2 a protective stop. Exit codes: 0 stopped as asked; 1 when a port cannot
be bound (or the control loop failed); 2 on bad arguments (e.g. a host outside 127.0.0.0/8); 3
when the recording failed (e.g. ``recording failed: disk full`` on stderr): the mock then
stops serving at once and the recording keeps, readable, everything written before the failure.

Test facility: ``URTRAJ_MOCK_TEST_DISK_BYTES=N`` makes the recording behave as if its file were
on a device of N bytes (writes past it fail with ENOSPC), for tests of a full disk that cannot
mount a small file system.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import dataclasses
import functools
import logging
import os
import signal
import sys
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from drivers.wire.mcap_records import RecordingWriteError
from planner.calibration import ArmCalibration, CalibrationError, read_calibration
from planner.collision import CollisionModel
from planner.controllers import CONTROLLERS, DEFAULT_CONTROLLER, ControllerGeneration
from planner.robot import ROBOTS, RobotModel

from .errors import MockError
from .loopback import check_loopback
from .recording import MockJournal, NullRecorder, open_recorder
from .runtime import MockRuntime, Ports

EXIT_OK, EXIT_RUNTIME, EXIT_USAGE, EXIT_RECORDING_FAILED = 0, 1, 2, 3
TEST_DISK_BYTES_ENV = "URTRAJ_MOCK_TEST_DISK_BYTES"
"""Environment variable of the disk-full test facility (see the module docstring)."""
DEFAULT_MODBUS_PORT = 502
GIL_SWITCH_INTERVAL_S = 0.0005
"""How long a thread of the mock process may keep the GIL while another waits for it (s;
CPython's default is 5 ms). The tick thread waits that long behind the event loop's thread
while it compiles a program that arrived on a script port: with a 3,000-line program, the
longest gap between ticks was 16.4-17.8 ms at 5 ms and 5.4-6.0 ms at 0.5 ms (three runs of
``benchmarks/mock_compile_ticks.py``)."""
RESTART_OFFLINE_S = 1.0
"""How long the ports stay closed after SIGUSR1 (an emulated controller restart), seconds."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="urtraj mock",
        description="Mock Universal Robots controller on loopback ports.",
        epilog=(
            f"exit status: {EXIT_OK} stopped (SIGINT/SIGTERM, --duration-s, dashboard shutdown); "
            f"{EXIT_RUNTIME} a port cannot be bound or the control loop failed; {EXIT_USAGE} "
            f"bad arguments; {EXIT_RECORDING_FAILED} the recording failed (e.g. disk full): "
            "the mock stops serving, the recording keeps what was written before the failure"
        ),
    )
    parser.add_argument("--host", default="127.0.0.1", help="address in 127.0.0.0/8")
    parser.add_argument(
        "--controller", choices=sorted(CONTROLLERS), default=None,
        help="controller generation (default: the --model's, else cb3)",
    )  # fmt: skip
    parser.add_argument(
        "--model", choices=list(ROBOTS), default=None, metavar="MODEL",
        help=f"the arm ({', '.join(ROBOTS)}; default: the controller's default arm, or the "
        "--calibration file's)",
    )  # fmt: skip
    parser.add_argument("--record", type=Path, default=None, metavar="REC.mcap")
    parser.add_argument(
        "--modbus-port",
        type=int,
        default=None,
        metavar="N",
        help=f"Modbus TCP port (default {DEFAULT_MODBUS_PORT}; 0 disables the Modbus server)",
    )
    parser.add_argument("--duration-s", type=float, default=None, metavar="S")
    parser.add_argument(
        "--record-state-every", type=int, default=1, metavar="N",
        help="record the simulated state every N control ticks (default 1: every tick)",
    )  # fmt: skip
    parser.add_argument(
        "--save-programs", type=Path, default=None, metavar="DIR",
        help="also write every program received on 30001-30003 to DIR",
    )  # fmt: skip
    parser.add_argument(
        "--calibration", type=Path, default=None, metavar="CAL.toml",
        help="the arm's calibration (urtraj calibration's format): reported in the kinematics "
        "info of 30001/30002 and used by the mock's kinematics (actual_TCP_pose, IK) "
        "(default: the nominal DH table, as URSim)",
    )  # fmt: skip
    parser.add_argument(
        "--programs", type=Path, default=None, metavar="DIR",
        help="the dashboard's program directory: 'load X' finds X here (a .script, or a .urp "
        "with its PolyScope-generated .script beside it); without it nothing can be loaded",
    )  # fmt: skip
    parser.add_argument(
        "--software-version", default=None, metavar="X.Y.Z",
        help="the controller software version the mock reports (version message, dashboard, "
        "RTDE get_urcontrol_version) and whose client-interface layouts it sends on "
        "30001/30002 (default: the --controller's, 3.15.8 or 5.15.0; same major version; CB3 "
        "from 3.2). 3.2-3.4 send the 46-byte robot mode data that clients written for them "
        "parse (python-urx 0.11.0); their real-time layout is not modelled: 30003 sends no "
        "state",
    )  # fmt: skip
    parser.add_argument(
        "--world", type=Path, default=None, metavar="SCENARIO.toml",
        help="the cell: a scenario's [[obstacle]] tables, tool geometry and clearances; a "
        "target that brings the arm into an obstacle raises a protective stop (an event); "
        "the arm starts at the scenario's start_configuration_deg, if it has one",
    )  # fmt: skip
    parser.add_argument("-v", "--verbose", action="store_true", help="log events to stderr")
    return parser


def with_software_version(spec: ControllerGeneration, text: str | None) -> ControllerGeneration:
    """``spec`` reporting software version ``text`` ("X.Y.Z" or "X.Y.Z.BUILD"; None: as is).

    Raises MockError for another major version than the generation's, a CB3 before 3.2 (no
    client-interface layout implemented) or a malformed version."""
    if text is None:
        return spec
    parts = text.split(".")
    if not 3 <= len(parts) <= 4 or not all(p.isdigit() and len(p) <= 9 for p in parts):
        raise MockError(f"--software-version {text!r}: expected X.Y.Z or X.Y.Z.BUILD (digits)")
    numbers = [int(p) for p in parts]
    major, minor, bugfix = numbers[:3]
    build = numbers[3] if len(numbers) == 4 else spec.version[3]
    if major != spec.version[0]:
        raise MockError(f"--software-version {text}: the {spec.name} controller runs "
                        f"{spec.version[0]}.x software")  # fmt: skip
    if (major == 3 and minor < 2) or minor > 255:
        raise MockError(f"--software-version {text}: client-interface layouts are implemented "
                        "from 3.2 on (CB3) and for 5.x")  # fmt: skip
    version = (major, minor, bugfix, build)
    return dataclasses.replace(
        spec, version=version, polyscope_version=".".join(str(v) for v in version)
    )


async def _serve(
    args: argparse.Namespace, calibration: ArmCalibration | None = None,
    robot: RobotModel | None = None,
) -> int:  # fmt: skip
    spec = with_software_version(CONTROLLERS[args.controller], args.software_version)
    robot = spec.default_robot if robot is None else robot
    metadata = {"controller": spec.name, "robot": robot.name, "host": args.host}
    if calibration is not None:
        metadata["calibration_checksum"] = calibration.checksum
    journal = MockJournal(NullRecorder(), record_state_every_n_ticks=args.record_state_every)
    try:
        journal.recorder = open_recorder(
            args.record, metadata, on_failure=journal.recording_failed,
            capacity_bytes=_test_disk_bytes(),
        )  # fmt: skip
    except RecordingWriteError as exc:
        print(f"urtraj mock: {exc}", file=sys.stderr)
        return EXIT_RECORDING_FAILED
    except OSError as exc:
        print(f"urtraj mock: cannot create {args.record}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    code = await _serve_with(args, spec, journal, calibration, robot)
    if code == EXIT_OK and journal.failure is not None:  # e.g. no room left for the summary
        print(f"urtraj mock: {journal.failure}", file=sys.stderr)
        return EXIT_RECORDING_FAILED
    return code


def _world(path: Path, robot: RobotModel) -> tuple[CollisionModel, NDArray[np.float64] | None]:
    """The cell of ``--world`` (a scenario file) for the mock's arm, and the scenario's start
    configuration (rad, (6,); where the arm waits), or None.

    Raises:
        MockError: unreadable or invalid, no obstacles, or for another arm.
    """
    from planner.collision import CollisionModel
    from planner.errors import PlannerError
    from planner.scenario import load_scenario

    try:
        scenario = load_scenario(str(path))
    except PlannerError as exc:
        raise MockError(f"--world: {exc}") from None
    world = scenario.world
    if world is None or not world.obstacles:
        raise MockError(f"--world {path}: the scenario has no [[obstacle]] tables")
    if scenario.robot.name != robot.name:
        raise MockError(f"--world {path}: a cell for a {scenario.robot.name}, the mock's arm is "
                        f"a {robot.name}")  # fmt: skip
    model = CollisionModel(world, robot.with_tcp(scenario.robot.tcp_in_flange_m_rad))
    start = scenario.start_configuration_rad
    if start is not None and model.contact(start) is not None:
        pair, d = model.contact(start)  # type: ignore[misc]
        raise MockError(f"--world {path}: the start configuration is in collision ({pair} "
                        f"penetrates {-d * 1e3:.1f} mm)")  # fmt: skip
    return model, start


async def _serve_with(
    args: argparse.Namespace, spec: ControllerGeneration, journal: MockJournal,
    calibration: ArmCalibration | None, robot: RobotModel,
) -> int:  # fmt: skip
    """Serve until asked to stop; finalizes ``journal`` (the recording) on the way out."""
    runtime = MockRuntime(spec, journal, calibration, robot, args.programs)
    if getattr(args, "world_model", None) is not None:
        runtime.controller.world, start = args.world_model
        if start is not None:
            runtime.controller.place_at(start)
    if args.save_programs is not None:
        args.save_programs.mkdir(parents=True, exist_ok=True)
        runtime.save_programs_dir = args.save_programs
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, runtime.request_stop, sig.name)
    # SIGUSR1 cuts every client socket and refuses connections for a while: a controller reboot
    restarts: set[asyncio.Task[None]] = set()

    def restart() -> None:
        task = asyncio.create_task(runtime.restart_servers(RESTART_OFFLINE_S))
        restarts.add(task)
        task.add_done_callback(restarts.discard)

    loop.add_signal_handler(signal.SIGUSR1, restart)
    # SIGHUP cuts every client socket, ports stay open: a cable pulled and plugged back in
    loop.add_signal_handler(signal.SIGHUP, runtime.drop_connections)
    # SIGUSR2 raises a protective stop, whatever is running (fault tests)
    loop.add_signal_handler(
        signal.SIGUSR2, runtime.call_locked, runtime.controller.protective_stop,
        "test trigger (SIGUSR2)",
    )  # fmt: skip
    tasks: list[asyncio.Task[None]] = []
    try:
        try:
            await runtime.start(args.host, Ports())
        except OSError as exc:
            print(f"urtraj mock: cannot bind {args.host}: {exc.strerror or exc}", file=sys.stderr)
            return EXIT_RUNTIME
        modbus = "off"
        port = DEFAULT_MODBUS_PORT if args.modbus_port is None else args.modbus_port
        if port:
            try:
                modbus_task = await _start_modbus(runtime, args.host, port)
            except MockError as exc:
                if args.modbus_port is not None:  # asked for explicitly: a hard error
                    raise
                # the default port 502 needs privileges: run without Modbus, say so once
                print(f"urtraj mock: {exc}; continuing without Modbus", file=sys.stderr)
                modbus_task = None
            if modbus_task is not None:
                tasks.append(modbus_task)
                modbus = str(port)
        ticks = asyncio.create_task(runtime.run_ticks())
        ticks.add_done_callback(functools.partial(_ticks_ended, runtime))
        tasks.append(ticks)
        if args.duration_s is not None:
            loop.call_later(args.duration_s, runtime.request_stop, "duration elapsed")
        journal.event("ready", f"controller={spec.name} model={robot.name}")
        print(
            f"urtraj mock ready host={args.host} rtde=30004 dashboard=29999 "
            f"script=30001,30002,30003 modbus={modbus} controller={spec.name} model={robot.name}",
            flush=True,
        )
        await runtime.stop_event.wait()
        journal.event("shutdown", runtime.stop_reason)
        if journal.failure is not None:
            print(f"urtraj mock: {journal.failure}", file=sys.stderr)
            return EXIT_RECORDING_FAILED
        if runtime.stop_reason.startswith("control loop failed"):
            print(f"urtraj mock: {runtime.stop_reason}", file=sys.stderr)
            return EXIT_RUNTIME
        return EXIT_OK
    finally:
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        await runtime.close()
        journal.close()


def _ticks_ended(runtime: MockRuntime, task: asyncio.Task[None]) -> None:
    """The control loop must only end when asked to: anything else stops the mock loudly."""
    if task.cancelled() or runtime.stop_event.is_set():
        return
    error = task.exception()
    logging.getLogger("urtraj.mock").error("control loop failed", exc_info=error)
    runtime.request_stop(f"control loop failed: {error!r}")


def _test_disk_bytes() -> int | None:
    """The simulated device size of :data:`TEST_DISK_BYTES_ENV`, bytes (None when unset)."""
    value = os.environ.get(TEST_DISK_BYTES_ENV)
    if not value:
        return None
    try:
        size = int(value)
    except ValueError:
        raise MockError(f"{TEST_DISK_BYTES_ENV} must be a byte count, got {value!r}") from None
    if size < 0:
        raise MockError(f"{TEST_DISK_BYTES_ENV} must be >= 0 bytes, got {size}")
    return size


async def _start_modbus(runtime: MockRuntime, host: str, port: int) -> asyncio.Task[None] | None:
    """Start the Modbus TCP server of :mod:`mocks.modbus_server` (None if unavailable)."""
    try:
        from .modbus_snapshot import modbus_task
    except ImportError as exc:
        logging.getLogger("urtraj.mock").warning("Modbus server unavailable: %s", exc)
        return None
    return await modbus_task(runtime, host, port)


def _arm(args: argparse.Namespace) -> tuple[RobotModel, ArmCalibration | None]:
    """The arm (nominal model) and its calibration from ``--model``, ``--controller`` and
    ``--calibration``; fills in ``args.controller`` (the model's generation by default)."""
    calibration = None
    if args.calibration is not None:
        try:
            calibration = read_calibration(args.calibration)
        except CalibrationError as exc:
            raise MockError(f"--calibration: {exc}") from None
    name = args.model
    if name is None and args.controller is None and calibration is not None:
        name = calibration.robot
    if name is None:
        args.controller = args.controller or DEFAULT_CONTROLLER
        robot = CONTROLLERS[args.controller].default_robot
    else:
        robot = ROBOTS[name]
        if args.controller is None:
            args.controller = robot.controller_generation
        elif args.controller != robot.controller_generation:
            raise MockError(f"--model {robot.name} runs on the {robot.controller_generation} "
                            f"controller, not --controller {args.controller}")  # fmt: skip
    if calibration is not None and calibration.robot != robot.name:
        raise MockError(f"--calibration {args.calibration}: robot {calibration.robot!r}, but the "
                        f"{args.controller} mock is a {robot.name}")  # fmt: skip
    return robot, calibration


def main(argv: list[str] | None = None) -> int:
    """Run the mock until SIGINT/SIGTERM or ``--duration-s``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    try:
        check_loopback(args.host)
        if args.duration_s is not None and not args.duration_s > 0:
            raise MockError(f"--duration-s must be > 0, got {args.duration_s}")
        if args.record_state_every < 1:
            raise MockError("--record-state-every must be >= 1")
        if args.modbus_port is not None and not 0 <= args.modbus_port <= 65535:
            raise MockError(f"--modbus-port must be in 0..65535, got {args.modbus_port}")
        if args.programs is not None and not args.programs.is_dir():
            raise MockError(f"--programs {args.programs}: not a directory")
        robot, calibration = _arm(args)
        with_software_version(CONTROLLERS[args.controller], args.software_version)
        arm = robot if calibration is None else calibration.apply(robot)
        args.world_model = None if args.world is None else _world(args.world, arm)
    except MockError as exc:
        print(f"urtraj mock: {exc}", file=sys.stderr)
        return EXIT_USAGE
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)  # the process is the mock's alone
    try:
        return asyncio.run(_serve(args, calibration, robot))
    except MockError as exc:
        print(f"urtraj mock: {exc}", file=sys.stderr)
        return EXIT_RUNTIME
