"""Skeleton roles from the shape of the skeleton, when its joint names say nothing.

Works on joint positions (a few frames of the clip, or the rest pose), in file units:

- the **legs** are the two chains that go down to the lowest points (the two lowest leaves
  whose common ancestor is well above them); the **pelvis** is where they branch (not
  necessarily the root);
- the **spine** leaves the pelvis upward (the branch reaching highest); the **arms** are the
  two longest chains that leave it sideways; the **chest** is where they branch; the
  **neck** is the first joint above the chest and the **head** the next one (the end of the
  spine when there is no other);
- along a leg, hip, knee, ankle and toe are four consecutive joints of the chain that are
  not zero-length helpers (a joint at its parent's position, CMU's ``LHipJoint``); a
  clavicle ahead of the upper arm, or a hip helper with a length, is skipped when the two
  bones after it are longer than the two bones from it (thigh and shin, upper arm and
  forearm are the long ones);
- **left and right** come from the side each chain lies on relative to the facing
  direction, the way the toes point (left = up x forward).

Anything it cannot tell apart (two equally low third legs, three equally long arms, left
from right) raises :class:`~fpca_robot.errors.RetargetError` naming the roles and joints.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fpca_robot.errors import RetargetError
from fpca_robot.motion.motion import Skeleton

__all__ = ["shape_roles", "zero_length"]

FloatArray = NDArray[np.float64]

_LIMB_SPLIT = 0.3      # a leg pair branches at least this fraction of the height above the feet
_TIE = 0.1             # a third leg within this fraction of the height is as plausible
_ARM_TIE = 0.8         # a third arm chain at least this fraction as long is as plausible
_SIDE_MIN = 0.2        # |mean lateral offset| / distance below this: left and right unclear


def zero_length(skeleton: Skeleton) -> NDArray[np.bool_]:
    """Per joint, whether it sits at its parent's position (a zero offset), shape (J,).

    The root is never zero-length. The tolerance is relative to the skeleton's largest
    offset, so it does not depend on the length unit.
    """
    norms = np.linalg.norm(skeleton.offsets, axis=1)
    scale = float(norms.max()) if norms.size else 0.0
    out = norms <= 1e-6 * max(scale, 1e-300)
    out[0] = False
    return np.asarray(out)


class _Tree:
    """Topology and mean geometry of a posed skeleton."""

    def __init__(self, skeleton: Skeleton, positions: FloatArray) -> None:
        self.sk = skeleton
        self.n = skeleton.n_joints
        self.parents = [int(p) for p in skeleton.parents]
        self.children = [skeleton.children(j) for j in range(self.n)]
        self.pos = positions
        self.mean = positions.mean(axis=0)
        self.up = np.zeros(3)
        self.up[1 if skeleton.up_axis == "Y" else 2] = 1.0
        self.h = self.mean @ self.up
        self.zero = zero_length(skeleton)
        self.leaves = [j for j in range(self.n) if not self.children[j]]

    def ancestors(self, j: int) -> list[int]:
        """``j`` and its ancestors up to the root."""
        out = [j]
        while self.parents[out[-1]] >= 0:
            out.append(self.parents[out[-1]])
        return out

    def lca(self, a: int, b: int) -> int:
        up = set(self.ancestors(a))
        return next(j for j in self.ancestors(b) if j in up)

    def path(self, top: int, bottom: int) -> list[int]:
        """Joints from below ``top`` down to ``bottom`` (inclusive), parent first."""
        chain = []
        j = bottom
        while j != top:
            if j < 0:
                raise ValueError("not a descendant")
            chain.append(j)
            j = self.parents[j]
        return chain[::-1]

    def subtree_leaves(self, j: int) -> list[int]:
        return [leaf for leaf in self.leaves if j in self.ancestors(leaf)]

    def length(self, a: int, b: int) -> float:
        return float(np.linalg.norm(self.mean[a] - self.mean[b]))

    def real(self, chain: list[int]) -> list[int]:
        """The joints of a chain that are not zero-length helpers."""
        return [j for j in chain if not self.zero[j]]

    def name(self, j: int) -> str:
        return self.sk.names[j]


def _pick(tree: _Tree, start: int, chain: list[int], n_roles: int) -> list[int]:
    """``n_roles`` consecutive real joints of a chain (see the module docstring)."""
    real = tree.real(chain)
    if len(real) < n_roles:
        raise RetargetError(f"the chain from {tree.name(start)} to {tree.name(chain[-1])} "
                            f"has {len(real)} joints of non-zero length, {n_roles} needed")
    best, best_len = 0, -1.0
    for k in (0, 1):
        if k + n_roles > len(real):
            break
        reach = tree.length(real[k], real[k + 1]) + tree.length(real[k + 1], real[k + 2])
        if reach > best_len + 1e-12:
            best, best_len = k, reach
    return real[best:best + n_roles]


def _legs(tree: _Tree) -> tuple[int, int, int]:
    """``(pelvis, leaf_a, leaf_b)``: where the legs branch and their two lowest leaves."""
    height = float(tree.h.max() - tree.h.min())
    if not height > 0:
        raise RetargetError("the skeleton has no height (every joint at one level)")
    leaves = sorted(tree.leaves, key=lambda j: float(tree.h[j]))

    def apart(a: int, b: int) -> bool:
        top = tree.lca(a, b)
        return bool(tree.h[top] - min(tree.h[a], tree.h[b]) >= _LIMB_SPLIT * height)

    first = leaves[0]
    others = [j for j in leaves[1:] if apart(first, j)]
    if not others:
        raise RetargetError(f"no legs: no two chains go down to the lowest points (the "
                            f"lowest is {tree.name(first)}, and no other chain branches "
                            "from it well above the ground)")
    second = others[0]
    third = [j for j in others[1:] if apart(second, j)
             and tree.h[j] - tree.h[second] < _TIE * height]
    if third:
        raise RetargetError(
            f"cannot tell the legs (l_hip, r_hip) apart: the chains ending at "
            f"{tree.name(first)}, {tree.name(second)} and {tree.name(third[0])} all go down "
            "to the lowest points; give the legs in a skeleton map")
    return tree.lca(first, second), first, second


def _spine(tree: _Tree, pelvis: int, legs: tuple[int, int]) -> tuple[list[int], list[int]]:
    """The spine path above the pelvis (up to a leaf) and the branches leaving it."""
    leg_children = {tree.path(pelvis, leaf)[0] for leaf in legs}
    starts = [c for c in tree.children[pelvis] if c not in leg_children]
    if not starts:
        raise RetargetError(f"no legs: the two lowest chains (ending at "
                            f"{tree.name(legs[0])} and {tree.name(legs[1])}) branch at "
                            f"{tree.name(pelvis)}, but no spine rises from there")

    def top(j: int) -> float:
        return max(float(tree.h[leaf]) for leaf in tree.subtree_leaves(j))

    cur = max(starts, key=top)
    sides = [c for c in starts if c != cur]
    path = []
    while True:
        path.append(cur)
        kids = tree.children[cur]
        if not kids:
            break
        nxt = max(kids, key=top)
        sides.extend(c for c in kids if c != nxt)
        cur = nxt
    return path, sides


def _arm_chain(tree: _Tree, start: int) -> tuple[list[int], float]:
    """Path from ``start`` to its farthest leaf, and that path's length."""
    best: list[int] = [start]
    best_len = -1.0
    for leaf in tree.subtree_leaves(start):
        chain = [start] + tree.path(start, leaf)
        total = sum(tree.length(a, b) for a, b in zip(chain[:-1], chain[1:], strict=True))
        if total > best_len:
            best, best_len = chain, total
    return best, best_len


def _arms(tree: _Tree, sides: list[int]) -> tuple[list[int], list[int]]:
    """The two arm chains among the spine's side branches."""
    chains = [_arm_chain(tree, s) for s in sides]
    chains = [c for c in chains if len(tree.real(c[0])) >= 3]
    chains.sort(key=lambda c: -c[1])
    if len(chains) < 2:
        raise RetargetError("found no arms: fewer than two chains of three joints leave the "
                            "spine sideways")
    if len(chains) > 2 and chains[2][1] >= _ARM_TIE * chains[1][1]:
        raise RetargetError(
            f"cannot tell the arms (l_shoulder, r_shoulder) apart: the chains from "
            f"{tree.name(chains[0][0][0])}, {tree.name(chains[1][0][0])} and "
            f"{tree.name(chains[2][0][0])} are about as long; give the arms in a skeleton map")
    return chains[0][0], chains[1][0]


def _left_first(tree: _Tree, a: int, b: int, forward: FloatArray, what: str) -> bool:
    """Whether joint ``a`` is on the left of joint ``b`` (else ``b`` is), over the frames."""
    left = np.cross(tree.up[None], forward)
    norm = np.linalg.norm(left, axis=1)
    ok = norm > 1e-12
    if not ok.any():
        raise RetargetError(f"cannot tell left from right ({what}): the feet point nowhere "
                            "horizontally")
    left = left[ok] / norm[ok, None]
    d = tree.pos[ok][:, a] - tree.pos[ok][:, b]
    dist = float(np.mean(np.linalg.norm(d, axis=1)))
    score = float(np.mean(np.einsum("fi,fi->f", d, left))) / max(dist, 1e-300)
    if abs(score) < _SIDE_MIN:
        raise RetargetError(f"cannot tell left from right ({what}: {tree.name(a)} and "
                            f"{tree.name(b)} lie neither side of the facing direction)")
    return score > 0


def shape_roles(skeleton: Skeleton, positions: FloatArray) -> dict[str, int]:
    """Every role's joint index, from the skeleton's shape.

    Args:
        skeleton: the skeleton.
        positions: world joint positions [file units] in one or more poses (frames of a
            clip, or the rest pose), shape (F, J, 3), in the skeleton's up axis.

    Returns:
        ``{role: joint index}`` for every role of :data:`fpca_robot.motion.skeletons.ROLES`.

    Raises:
        RetargetError: no legs, no spine or arms, or roles it cannot tell apart; the
            message names them and the joints (without the clip's name).
    """
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1:] != (skeleton.n_joints, 3) or pos.shape[0] == 0:
        raise RetargetError(f"positions of shape {pos.shape}: expected (F, "
                            f"{skeleton.n_joints}, 3)")
    tree = _Tree(skeleton, pos)
    pelvis, leaf_a, leaf_b = _legs(tree)
    legs = [_pick(tree, pelvis, tree.path(pelvis, leaf), 4) for leaf in (leaf_a, leaf_b)]
    spine_path, sides = _spine(tree, pelvis, (leaf_a, leaf_b))
    try:
        arm_chains = _arms(tree, sides)
    except RetargetError as exc:
        if "found no arms" not in str(exc):
            raise
        raise RetargetError(
            f"no legs: the chains going down to the lowest points (ending at "
            f"{tree.name(leaf_a)} and {tree.name(leaf_b)}) branch at {tree.name(pelvis)}, and "
            "no spine with two arms rises from there (an upper body alone?)") from None
    arms = [_pick(tree, chain[0], chain, 3) for chain in arm_chains]
    chest = tree.lca(arms[0][0], arms[1][0])
    if chest not in spine_path:
        raise RetargetError(f"the arms from {tree.name(arms[0][0])} and "
                            f"{tree.name(arms[1][0])} do not branch from the spine")
    above = tree.real(spine_path[spine_path.index(chest) + 1:])
    if not above:
        raise RetargetError(f"no neck or head: nothing rises above {tree.name(chest)}, "
                            "where the arms branch")
    neck, head = above[0], above[1] if len(above) > 1 else above[0]
    below = tree.real(spine_path[:spine_path.index(chest)])
    spine = below[0] if below else chest
    # Facing: the way the lower foot points (the foot on the ground, flat), per frame.
    steps = np.stack([pos[:, leg[3]] - pos[:, leg[2]] for leg in legs])
    steps -= np.einsum("lf,i->lfi", steps @ tree.up, tree.up)
    lower = np.argmin(np.stack([pos[:, leg[3]] @ tree.up for leg in legs]), axis=0)
    forward = steps[lower, np.arange(pos.shape[0])]
    a_left = _left_first(tree, legs[0][0], legs[1][0], forward, "the legs, l_hip and r_hip")
    left_leg, right_leg = (legs[0], legs[1]) if a_left else (legs[1], legs[0])
    a_left = _left_first(tree, arms[0][0], arms[1][0], forward,
                         "the arms, l_shoulder and r_shoulder")
    left_arm, right_arm = (arms[0], arms[1]) if a_left else (arms[1], arms[0])
    roles = {"pelvis": pelvis, "spine": spine, "chest": chest, "neck": neck, "head": head}
    for side, leg, arm in (("l", left_leg, left_arm), ("r", right_leg, right_arm)):
        roles.update({f"{side}_{r}": j for r, j in zip(("hip", "knee", "ankle", "toe"), leg,
                                                         strict=True)})
        roles.update({f"{side}_{r}": j for r, j in zip(("shoulder", "elbow", "wrist"), arm,
                                                         strict=True)})
    return roles
