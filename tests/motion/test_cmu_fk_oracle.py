"""The BVH reader's forward kinematics on a real CMU clip, against an independent oracle.

CMU files are a classic trap for readers: per-joint ``Zrotation Yrotation Xrotation``
channels, a 6-channel root, the 1/0.45-inch unit. The oracle here shares no code with the
project: its own tokenizer of the HIERARCHY, SciPy's intrinsic Euler rotations, its own
chain of transforms.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from fpca_robot.motion.bvh import read_bvh
from fpca_robot.motion.bvh_guess import UNIT_CANDIDATES
from fpca_robot.motion.kinematics import global_transforms

FRAMES = (0, 237, 501, 993)


def _oracle(path: Path, frames: tuple[int, ...]) -> tuple[list[str], np.ndarray]:
    """Joint names and positions (frames, joints, 3) in file units, computed from the text."""
    head, motion = path.read_text().split("MOTION")
    toks = head.split()
    joints: list[tuple[str, int, np.ndarray, list[str]]] = []
    stack: list[int | None] = []
    cur: int | None = None
    i = 0
    while i < len(toks):
        tok = toks[i]
        if tok in ("ROOT", "JOINT"):
            parent = next((s for s in reversed(stack) if s is not None), -1)
            joints.append((toks[i + 1], parent, np.zeros(3), []))
            cur = len(joints) - 1
            i += 2
        elif tok == "End":
            cur = None
            i += 2
        elif tok == "{":
            stack.append(cur)
            i += 1
        elif tok == "}":
            stack.pop()
            i += 1
        elif tok == "OFFSET":
            if cur is not None:
                joints[cur][2][:] = [float(v) for v in toks[i + 1:i + 4]]
            i += 4
        elif tok == "CHANNELS":
            n = int(toks[i + 1])
            if cur is not None:
                joints[cur][3].extend(toks[i + 2:i + 2 + n])
            i += 2 + n
        else:
            i += 1
    rows = motion.strip().splitlines()[2:]
    out = np.zeros((len(frames), len(joints), 3))
    for k, frame in enumerate(frames):
        values = [float(v) for v in rows[frame].split()]
        col = 0
        world: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for j, (_, parent, offset, channels) in enumerate(joints):
            t = offset.copy()
            axes, angles = "", []
            for ch in channels:
                if ch.endswith("position"):
                    t["XYZ".index(ch[0])] = values[col]
                else:
                    axes += ch[0]
                    angles.append(values[col])
                col += 1
            r = (Rotation.from_euler(axes.upper(), angles, degrees=True).as_matrix()
                 if axes else np.eye(3))
            if parent < 0:
                world[j] = (r, t)
            else:
                pr, pt = world[parent]
                world[j] = (pr @ r, pt + pr @ t)
            out[k, j] = world[j][1]
    return [name for name, _, _, _ in joints], out


def test_cmu_forward_kinematics_match_an_independent_oracle(cmu_dir: Path) -> None:
    path = cmu_dir / "131_01.bvh"
    motion = read_bvh(path)
    names, expected = _oracle(path, FRAMES)
    assert list(motion.skeleton.names) == names
    _, pos = global_transforms(motion)
    np.testing.assert_allclose(pos[list(FRAMES)], expected, atol=1e-9)
    # the CMU unit (1/0.45 inch): a 0.8 m leg, not an 8 m or 14 m one
    assert motion.skeleton.unit_m == UNIT_CANDIDATES["cmu"]
    hip, ankle = names.index("LeftHip"), names.index("LeftAnkle")
    leg = np.linalg.norm(pos[0, hip] - pos[0, ankle]) * motion.skeleton.unit_m
    assert 0.7 < leg < 0.9
