"""Feet that end in an End Site: a toe joint made from it.

Some exporters (Axis Neuron's Perception Neuron BVH files) end each foot in an End Site
instead of a toe joint. The toe role needs a joint (its path gives the foot's contacts,
its height the ground), so :func:`with_toe_joints` turns such an End Site into a joint
``<ankle>_Toe`` at the same place, with three rotation channels that stay zero: the clip
moves exactly as before, and a BVH written from it has that joint.
"""

from __future__ import annotations

import numpy as np

from fpca_robot.motion.motion import Motion, Skeleton
from fpca_robot.motion.roles import name_roles

__all__ = ["bare_ankles", "with_toe_joints"]

_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")


def bare_ankles(skeleton: Skeleton) -> list[int]:
    """Ankles (by name) with no toe joint below them but an End Site, left first.

    A side whose toe a skeleton map gives (:attr:`Skeleton.roles`) is left alone.
    """
    found, _ = name_roles(skeleton)
    out = []
    for side in "lr":
        ankle = found.get(f"{side}_ankle")
        if ankle is None or f"{side}_toe" in found or f"{side}_toe" in skeleton.roles:
            continue
        if not skeleton.children(ankle) and ankle in skeleton.end_sites \
                and float(np.linalg.norm(skeleton.end_sites[ankle])) > 0:
            out.append(ankle)
    return out


def with_toe_joints(motion: Motion) -> Motion:
    """The motion with a toe joint in place of each bare ankle's End Site.

    Returns:
        ``motion`` itself when no ankle is bare (see :func:`bare_ankles`); otherwise the
        motion on a skeleton with one more joint per bare ankle (appended after the
        others, named ``<ankle>_Toe``, at the End Site's offset, with zero rotations and
        a zero-length End Site of its own).
    """
    sk = motion.skeleton
    ankles = bare_ankles(sk)
    if not ankles:
        return motion
    names = list(sk.names)
    parents = list(sk.parents)
    offsets = [sk.offsets]
    ends = {j: off for j, off in sk.end_sites.items() if j not in ankles}
    for k, ankle in enumerate(ankles):
        name = f"{sk.names[ankle]}_Toe"
        while name in names:
            name += "_"
        names.append(name)
        parents.append(ankle)
        offsets.append(np.asarray(sk.end_sites[ankle], dtype=np.float64)[None])
        ends[sk.n_joints + k] = np.zeros(3)
    n_new = len(ankles)
    skeleton = Skeleton(tuple(names), np.array(parents), np.vstack(offsets),
                        sk.rotation_orders + ("ZXY",) * n_new,
                        sk.position_channels + ("",) * n_new,
                        sk.channel_layout + (_CHANNELS,) * n_new, ends, sk.up_axis,
                        sk.unit_m, dict(sk.roles))
    eye = np.broadcast_to(np.eye(3), (motion.n_frames, n_new, 3, 3))
    rot = np.concatenate([motion.rotations, eye], axis=1)
    new_offsets = skeleton.offsets[sk.n_joints:]
    tr = np.concatenate([motion.translations,
                         np.broadcast_to(new_offsets, (motion.n_frames, n_new, 3))], axis=1)
    return Motion(skeleton, rot, tr, motion.fps, motion.name)
