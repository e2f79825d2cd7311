"""The RTDE setpoint program run by the mock: fed through RTDE input registers by the project's
own RTDE client, it servos to each setpoint it is given; a feed that stops trips the watchdog."""

from __future__ import annotations

import random
import time
from pathlib import Path

import numpy as np

from drivers.analysis.compare import compare
from drivers.stream.program_upload import send_script
from drivers.stream.rtde_client import RtdeClient
from drivers.wire.mcap_writer import read_commands, read_messages
from urscript.rtde_program import RtdeCommand, RtdeProgramState, RtdeRegisters, render_rtde_program

from .mockproc import TIMEOUT_UNIT_S, running_mock
from .test_drivers_helpers import HOME_Q_RAD, UR5, smooth_trajectory


def test_setpoints_are_executed_and_a_stopped_feed_trips_the_watchdog(tmp_path: Path) -> None:
    regs = RtdeRegisters(24)
    # a stale limit far beyond the watchdog's 100 ms, so the watchdog is what stops the program
    program = render_rtde_program(controller="cb3", watchdog_min_frequency_hz=10.0,
                                  max_stale_ticks=500)  # fmt: skip
    q = smooth_trajectory(1.0, 0.008).q_rad
    record = tmp_path / "mock.mcap"
    names = [f"input_double_register_{i}" for i in regs.setpoint_double_registers]
    seq_name = f"input_int_register_{regs.sequence_input_int_register}"
    cmd_name = f"input_int_register_{regs.command_input_int_register}"
    echo_name = f"output_int_register_{regs.echo_output_int_register}"
    state_name = f"output_int_register_{regs.state_output_int_register}"
    s0 = random.randint(1, 2**30)
    with running_mock("--controller", "cb3", "--record", str(record)) as mock:
        with RtdeClient(mock.host) as client:
            client.setup_outputs(["runtime_state", *regs.output_fields], 125.0)
            recipe = client.setup_inputs(regs.input_fields)
            client.start()

            def send(row: np.ndarray, seq: int, cmd: int) -> None:
                values: dict[str, object] = dict(zip(names, row.tolist(), strict=True))
                values[seq_name], values[cmd_name] = seq, cmd
                client.send(recipe, values)

            send(HOME_Q_RAD, s0, RtdeCommand.WAIT)
            send_script(mock.host, program)
            deadline = time.monotonic() + 2 * TIMEOUT_UNIT_S
            while True:  # handshake: READY with our S0 echoed
                out = client.receive()
                send(HOME_Q_RAD, s0, RtdeCommand.WAIT)
                if out[state_name] == RtdeProgramState.READY and out[echo_name] == s0:
                    break
                assert time.monotonic() < deadline, f"no READY: {out}"
            k = 0
            while k < q.shape[0]:  # lockstep: the next setpoint once the previous is echoed
                out = client.receive()
                if out[echo_name] == s0 + k:
                    send(q[k], s0 + 1 + k, RtdeCommand.SERVO)
                    k += 1
                assert time.monotonic() < deadline + 4 * TIMEOUT_UNIT_S, f"stalled at {k}: {out}"
            while client.receive()[echo_name] != s0 + q.shape[0]:
                pass
            stopped_feed_ns = time.monotonic_ns()
            # the feed stops: no more input packages; the program must be stopped by the watchdog
            deadline = time.monotonic() + 2 * TIMEOUT_UNIT_S
            while client.receive()["runtime_state"] == 2:
                assert time.monotonic() < deadline, "the program kept running without a feed"
            stopped_after_s = (time.monotonic_ns() - stopped_feed_ns) * 1e-9
    servo = [c for c in read_commands(record) if c.command == "servoj"]
    executed = np.array([c.q_rad for c in servo])
    # every setpoint given was executed, in order, bit-identical (the handshake holds aside)
    matches = [int(np.flatnonzero(np.all(executed == row, axis=1))[0]) for row in q]
    assert matches == sorted(matches)
    # the program declares each target's source: the extrapolations (over the lockstep's late
    # setpoints and after the last one, until the watchdog) are extras, never plan samples
    declared = [c.extra.get("setpoint_source") for c in servo]
    assert set(declared) == {"plan", "extrapolation"}
    assert declared[-1] == "extrapolation"
    assert [declared[i] for i in matches] == ["plan"] * len(q)
    result = compare(q, servo, UR5, 0.008)
    counts = result["source_counts"]
    assert counts["plan"] == len(q) and counts["extra"] == 0 and counts["stop_ramp"] == 0
    assert counts["extrapolation"] == declared.count("extrapolation") == result["extra_setpoints"]
    assert result["missing"] == 0 and result["max_joint_error_rad"] == 0.0
    events = read_messages(record).on_topic("/events")
    kinds = [m.message["name"] for m in events]
    assert "watchdog" in kinds, kinds
    # 10 Hz watchdog: about 100 ms after the last package (sent a tick or two before the echo)
    assert 0.05 < stopped_after_s < 1.0, stopped_after_s
