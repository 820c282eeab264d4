"""The twin's servos see their joint through Homing Offset and reverse mode, over the SDK.

E-manual (X series, Homing Offset(20), Drive Mode(10)): "Present Position = Actual Position
+ Homing Offset"; in reverse mode the direction of position, velocity and current is
inverted, and the offset's sign is not. Moving Status(123): bit 0 in position, bit 1
profile ongoing, bit 3 following error, bits 4-5 the profile (a step here).
"""

from __future__ import annotations

import math

import dynamixel_sdk as sdk
import numpy as np
import pytest

from fpca_robot.robot import load_robot
from fpca_robot.robot.config import RobotConfig
from fpca_robot.twin.servo_twin import ServoTwin
from hw.ports import EmulatedPortHandler

DRIVE, MODE, OFFSET, TORQUE, GOAL, PRESENT_POS, PRESENT_VEL, MOVING_STATUS = \
    10, 11, 20, 64, 116, 132, 128, 123
JOINT = "head_pan"


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load_robot("op3")


def _signed(v: int) -> int:
    return v - (1 << 32) if v & 0x80000000 else v


class _Sdk:
    def __init__(self, twin: ServoTwin):
        self.twin = twin
        self.port = EmulatedPortHandler(twin.bus)
        assert self.port.openPort()
        self.packet = sdk.PacketHandler(2.0)

    def write(self, servo_id: int, address: int, size: int, value: int) -> None:
        fn = {1: self.packet.write1ByteTxRx, 4: self.packet.write4ByteTxRx}[size]
        result, error = fn(self.port, servo_id, address, value & 0xFFFFFFFF)
        assert result == sdk.COMM_SUCCESS and error == 0, (address, value, result, error)

    def read(self, servo_id: int, address: int, size: int) -> int:
        fn = {1: self.packet.read1ByteTxRx, 4: self.packet.read4ByteTxRx}[size]
        value, result, error = fn(self.port, servo_id, address)
        assert result == sdk.COMM_SUCCESS and error & 0x7F == 0
        return _signed(value) if size == 4 else value

    def wait(self, servo_id: int, seconds: float) -> None:
        end = self.twin.bus.now() + seconds
        while self.twin.bus.now() < end:
            self.read(servo_id, PRESENT_POS, 4)
            self.twin.bus.advance(0.008)


def test_homing_offset_and_reverse_apply_to_the_simulated_joint(robot: RobotConfig) -> None:
    twin = ServoTwin(robot.joint_names, [j.id for j in robot.joints],
                     initial_q=robot.standing_q(), wire_model=False, record_every_s=None)
    link = _Sdk(twin)
    j = robot.index(JOINT)
    sid = twin.servo_ids[j]
    actual = link.read(sid, PRESENT_POS, 4)  # factory frame: present = actual
    link.write(sid, OFFSET, 4, 300)
    assert link.read(sid, PRESENT_POS, 4) == actual + 300
    link.write(sid, DRIVE, 1, 0x01)  # reverse: present = -actual + offset
    assert link.read(sid, PRESENT_POS, 4) == -actual + 300
    link.write(sid, MODE, 1, 4)  # Extended Position: a negative Present Position is a goal
    q0 = twin.joint_positions()[j]
    # a goal 200 ticks above Present Position turns the physical shaft 200 ticks *down*
    link.write(sid, TORQUE, 1, 1)
    goal = -actual + 300 + 200
    link.write(sid, GOAL, 4, goal)
    link.wait(sid, 1.0)
    dq = twin.joint_positions()[j] - q0
    assert dq == pytest.approx(-200 * 2 * math.pi / 4096, abs=math.radians(2.0))
    assert abs(link.read(sid, PRESENT_POS, 4) - goal) <= 25  # 2 deg: stiffness, friction
    status = link.read(sid, MOVING_STATUS, 1)
    assert status & 0x30 == 0 and not status & 0x08  # a step profile, no following error
    # while it moves, velocity reads in the register frame: positive toward the goal
    link.write(sid, GOAL, 4, goal + 400)
    link.wait(sid, 0.05)
    assert _signed(link.read(sid, PRESENT_VEL, 4)) > 0
    assert twin.data.qvel[twin.dof_indices[j]] < 0  # the joint turns the other way
    assert link.read(sid, MOVING_STATUS, 1) & 0x03 == 0x02  # not in position, ongoing


def test_the_twin_models_the_wire_by_default(robot: RobotConfig) -> None:
    twin = ServoTwin(robot.joint_names[:2], [j.id for j in robot.joints][:2],
                     record_every_s=None)
    assert twin.bus.wire_model
    link = _Sdk(twin)
    t0 = twin.bus.now()
    link.read(twin.servo_ids[0], PRESENT_POS, 4)
    # request 14 bytes, Return Delay Time 250 (500 us), reply 15 bytes at 2 Mbps
    assert twin.bus.now() - t0 >= 29 * 10 / 2e6 + 500e-6 - 1e-9
    assert np.isfinite(twin.joint_positions()).all()


def test_tracking_errors_read_goals_in_the_register_frame(robot: RobotConfig) -> None:
    """A goal written through a Homing Offset and reverse mode is tracked as the joint angle
    it commands: the error is as small as for a servo in the factory frame."""
    twin = ServoTwin(robot.joint_names, [j.id for j in robot.joints],
                     initial_q=robot.standing_q(), wire_model=False, record_every_s=0.01)
    link = _Sdk(twin)
    moved = {robot.index(JOINT): (500, 0x01), robot.index("head_tilt"): (0, 0x00)}
    for j, (offset, drive) in moved.items():
        sid = twin.servo_ids[j]
        link.write(sid, OFFSET, 4, offset)
        link.write(sid, DRIVE, 1, drive)
        link.write(sid, MODE, 1, 4)  # Extended Position: a reversed position may be < 0
        link.write(sid, TORQUE, 1, 1)
        # 150 ticks past where the joint stands, in the servo's own frame
        link.write(sid, GOAL, 4, link.read(sid, PRESENT_POS, 4) + 150)
    link.wait(twin.servo_ids[robot.index(JOINT)], 1.0)
    t, err = twin.tracking_errors()
    assert t.size > 50
    for j in moved:
        settled = np.abs(err[-20:, j])
        assert np.isfinite(settled).all() and settled.max() < math.radians(2.0), (j, settled)
    # the reverse-mode goal turned its joint down, the factory-frame one up
    q = twin.joint_positions() - robot.standing_q()
    step = 150 * 2 * math.pi / 4096
    assert q[robot.index(JOINT)] == pytest.approx(-step, abs=math.radians(2.0))
    assert q[robot.index("head_tilt")] == pytest.approx(step, abs=math.radians(2.0))
