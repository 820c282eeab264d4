"""``fpca-robot mock-bus``: the wire model on by default, stalled servos that overheat."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time

import dynamixel_sdk as sdk
import pytest

from fpca_robot.cli import build_parser

PH = sdk.PacketHandler(2.0)
TORQUE, GOAL, PRESENT_POS, HW_ERROR = 64, 116, 132, 70


def test_the_wire_model_is_on_unless_turned_off() -> None:
    parser = build_parser()
    assert parser.parse_args(["mock-bus"]).wire_model is True
    assert parser.parse_args(["mock-bus", "--no-wire-model"]).wire_model is False
    args = parser.parse_args(["mock-bus", "--stall", "3", "--stall", "5", "--thermal-tau", "2"])
    assert args.stall == [3, 5] and args.thermal_tau == 2.0


def test_a_stalled_servo_on_the_mock_bus_overheats() -> None:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "fpca_robot", "mock-bus", "--ids", "1-2",
                             "--stall", "2", "--thermal-tau", "0.2", "--no-wire-model"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 30.0)
        assert ready, "mock-bus printed nothing within 30 s"
        port = sdk.PortHandler(proc.stdout.readline().strip())
        assert port.openPort() and port.setBaudRate(2_000_000)
        try:
            for servo_id in (1, 2):
                assert PH.write1ByteTxRx(port, servo_id, TORQUE, 1) == (sdk.COMM_SUCCESS, 0)
                here, result, _ = PH.read4ByteTxRx(port, servo_id, PRESENT_POS)
                assert result == sdk.COMM_SUCCESS
                assert PH.write4ByteTxRx(port, servo_id, GOAL, here + 400)[0] == \
                    sdk.COMM_SUCCESS
            deadline = time.monotonic() + 10.0
            while PH.read1ByteTxRx(port, 2, HW_ERROR)[0] == 0:
                assert time.monotonic() < deadline, "the stalled servo never overheated"
                time.sleep(0.05)
            status, result, error = PH.read1ByteTxRx(port, 2, HW_ERROR)
            assert (status, result) == (0x04, sdk.COMM_SUCCESS) and error & 0x80  # Alert
            assert PH.read1ByteTxRx(port, 2, TORQUE)[0] == 0  # Overheating shuts it down
            assert PH.read1ByteTxRx(port, 1, HW_ERROR)[:2] == (0, sdk.COMM_SUCCESS)
        finally:
            port.closePort()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_stall_of_a_missing_servo_is_one_line() -> None:
    proc = subprocess.run([sys.executable, "-m", "fpca_robot", "mock-bus", "--ids", "1-2",
                           "--stall", "9"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "fpca-robot mock-bus: error: --stall 9: no emulated servo has that ID; IDs: 1, 2"]


@pytest.mark.parametrize("value", ["0", "-1", "nan", "x"])
def test_thermal_tau_must_be_a_positive_time(value: str,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["mock-bus", "--thermal-tau", value])
    assert "--thermal-tau" in capsys.readouterr().err
