"""The OP3 sub-controller (OpenCR, ID 200) on the emulated bus, through ``dynamixel_sdk``."""

from __future__ import annotations

import math
import time

import dynamixel_sdk as sdk
import numpy as np
import pytest

from hw.bus import DynamixelBus
from hw.emulator import VirtualBus
from hw.errors import BusError, ServoError
from hw.imu import ImuReader
from hw.opencr import MODEL_NUMBER, OpenCrEmulator
from hw.ports import EmulatedPortHandler, PtyBridge
from hw.streamer import StreamConfig, Streamer
from hw.units import ServoGroup, ServoSpec

PH = sdk.PacketHandler(2.0)
pytestmark = pytest.mark.usefixtures("no_bus_left_open")


def _bus(**kw: object) -> tuple[VirtualBus, OpenCrEmulator]:
    vbus = VirtualBus(**kw)  # type: ignore[arg-type]
    for i in (1, 2):
        vbus.add_servo(i, return_delay_time=0)
    board = OpenCrEmulator()
    vbus.add_device(board)
    return vbus, board


def test_it_answers_ping_read_and_bulk_read_like_a_servo() -> None:
    """OPEN-CR.device: model_number 0, gyro_x/y/z 32-36, acc_x/y/z 38-42 (signed, 2 bytes);
    op3 open_cr_module: 16.4 units per deg/s, 16384 per g, x and y negated."""
    vbus, board = _bus(wire_model=False)
    port = EmulatedPortHandler(vbus)
    port.openPort()
    assert PH.ping(port, 200) == (MODEL_NUMBER, sdk.COMM_SUCCESS, 0)
    board.set_imu((0.1, -0.2, 0.3), (0.0, 0.0, 9.80665), (0.05, -0.1, 1.0))
    raw, result, _ = PH.readTxRx(port, 200, 32, 6)
    assert result == sdk.COMM_SUCCESS
    gx, gy, gz = (int.from_bytes(bytes(raw[k:k + 2]), "little", signed=True) for k in (0, 2, 4))
    assert gx == round(-math.degrees(0.1) * 16.4) and gy == round(math.degrees(0.2) * 16.4)
    assert gz == round(math.degrees(0.3) * 16.4)
    bulk = sdk.GroupBulkRead(port, PH)
    assert bulk.addParam(1, 132, 4) and bulk.addParam(200, 38, 6)
    assert bulk.txRxPacket() == sdk.COMM_SUCCESS
    assert bulk.getData(1, 132, 4) == 2048
    assert bulk.getData(200, 42, 2) == 16384  # acc_z: 1 g
    sync = sdk.GroupSyncRead(port, PH, 30, 2)
    assert sync.addParam(200) and sync.txRxPacket() == sdk.COMM_SUCCESS
    assert sync.getData(200, 31, 1) == 120  # 12.0 V
    assert PH.write2ByteTxRx(port, 200, 32, 1)[1] == 0x07  # gyro is read-only: Access
    assert PH.write1ByteTxRx(port, 200, 32, 1)[1] == 0x05  # half an item: Data Length
    assert PH.write1ByteTxRx(port, 200, 25, 1) == (sdk.COMM_SUCCESS, 0)
    assert board.get("led") == 1
    with pytest.raises(BusError, match="3 finite values"):
        board.set_imu((0.0, math.nan, 0.0), (0.0, 0.0, 9.8))


def test_the_reader_returns_body_frame_si_values_over_a_pty() -> None:
    vbus, board = _bus(clock=time.monotonic)
    board.set_imu((0.5, -0.25, 0.125), (1.0, -2.0, 9.0), (0.1, -0.2, 0.3))
    board.set_voltage(11.6)
    with PtyBridge(vbus) as bridge:
        assert bridge.path is not None
        with DynamixelBus(bridge.path, torque_off_on_close=False) as bus:
            sample = ImuReader(bus).read()
            with pytest.raises(ServoError, match="not the sub-controller"):
                ImuReader(bus, 1)
    np.testing.assert_allclose(sample.gyro_rad_s, (0.5, -0.25, 0.125), atol=math.radians(1 / 16.4))
    np.testing.assert_allclose(sample.accel_m_s2, (1.0, -2.0, 9.0), atol=9.81 / 16384)
    np.testing.assert_allclose(sample.rpy_rad, (0.1, -0.2, 0.3), atol=math.radians(0.01))
    assert sample.voltage_v == pytest.approx(11.6)


def test_the_streamer_reads_the_imu_every_cycle() -> None:
    vbus, board = _bus()
    group = ServoGroup([ServoSpec(f"j{i}", i, min_rad=-1.0, max_rad=1.0) for i in (1, 2)])
    updates = []

    def step(k: int) -> None:  # what the simulation does each physics step
        board.set_imu((0.0, 0.01 * k, 0.0), (0.0, 0.0, 9.80665))
        updates.append(k)

    t = np.linspace(0.0, 0.5, 51)
    q = np.zeros((51, 2))
    with DynamixelBus(EmulatedPortHandler(vbus), torque_off_on_close=False) as bus:
        streamer = Streamer(bus, group, config=StreamConfig(), clock=vbus.now,
                            sleep=vbus.advance, on_cycle=step, imu=ImuReader(bus))
        stats = streamer.run(t, q)
    assert stats.stopped_reason == "completed"
    assert stats.imu_reads == stats.cycles and stats.imu_failures == 0
    assert streamer.last_imu is not None
    # the last cycle only checks the end: the last reading is of the step before it
    assert streamer.last_imu.gyro_rad_s[1] == pytest.approx(0.01 * updates[-2], abs=1e-3)
