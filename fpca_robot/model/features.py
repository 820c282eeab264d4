"""Motion <-> pose feature matrix (T, D), continuous in every rotation channel.

Per frame, the pose is a vector of rotation vectors, one per varying joint:

- the **pelvis** (the ``pelvis`` role of :mod:`fpca_robot.motion.roles`, or the root) in the
  world frame after removing the clip's heading: a rotation about the up axis so that the
  clip's travel (first to last pelvis position) points forward (+Z with Y up, +X with Z up);
- every other joint below it, in its local frame.

Each joint's rotation ``R`` is written relative to a per-joint reference ``R_ref`` (the
quaternion mean over the training set) as ``log(R_ref^-1 R)``, taking the quaternion of the
relative rotation in the hemisphere ``w >= 0``: no Euler angles, so channels that sit near
+-180 deg in a BVH file do not wrap, and the features are continuous as long as a joint
stays within 180 deg of its reference. The root translation is not a feature: the pelvis
path (heading removed, horizontally relative to its start) is kept apart as the root path.
Joints whose rotation never varies (the Bandai ``joint_Root``) are not features and are
restored constant; joints above the pelvis keep their reference rotation and rest offset.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca_robot.errors import FitError, ModelFileError
from fpca_robot.model.pelvis import (
    ancestors,
    descends_from,
    pelvis_index,
    raw_quaternions,
    up_forward,
    up_forward_axes,
)
from fpca_robot.motion.motion import Motion, Skeleton
from fpca_robot.motion.quaternions import matrix_to_quat_fast as _matrix_to_quat
from fpca_robot.motion.quaternions import quat_conj as _conj
from fpca_robot.motion.quaternions import quat_exp, quat_log, quat_mean, quat_mul
from fpca_robot.motion.rotations import axis_rotation, quat_to_matrix

__all__ = ["ClipFeatures", "FeatureSpec", "up_forward_axes"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_CONSTANT_TOL = 1e-9  # [rad]: a joint that never moves further than this is constant


@dataclass(frozen=True)
class ClipFeatures:
    """One clip in feature form.

    Attributes:
        name: the clip's name.
        features: pose features [rad], shape (T, D).
        root: pelvis path in the heading-free world frame [skeleton units], shape (T, 3):
            horizontal components relative to the first frame, the up component absolute.
        heading: the removed heading [rad] about the up axis (travel direction's angle
            from forward toward left).
        fps: frame rate [1/s].
    """

    name: str
    features: FloatArray
    root: FloatArray
    heading: float
    fps: float

    @property
    def duration(self) -> float:
        """Duration [s]."""
        return self.features.shape[0] / self.fps


@dataclass(frozen=True, eq=False)
class FeatureSpec:
    """What turns motions of one skeleton into features and back.

    Attributes:
        skeleton: the skeleton of every clip.
        pelvis: index of the joint whose world rotation is the first feature joint.
        joints: feature joints in feature order (pelvis first when it varies), shape (n,).
        references: reference quaternion (w, x, y, z) of each feature joint, shape (n, 4).
        constant_rotations: rotation restored for every joint that is not a feature
            (reference of a constant joint; for joints above the pelvis, their mean),
            shape (J, 3, 3).
        translations: local translation restored for every joint below the pelvis
            [skeleton units] (the mean over the training set), shape (J, 3).
    """

    skeleton: Skeleton
    pelvis: int
    joints: IntArray
    references: FloatArray
    constant_rotations: FloatArray
    translations: FloatArray

    @property
    def n_features(self) -> int:
        """Feature dimension ``D = 3 n``."""
        return 3 * int(self.joints.shape[0])

    @property
    def feature_names(self) -> list[str]:
        """``joint.rx``, ``joint.ry``, ``joint.rz`` per feature column."""
        return [f"{self.skeleton.names[j]}.r{a}" for j in self.joints for a in "xyz"]

    # -- fitting ------------------------------------------------------------------------

    @classmethod
    def fit(cls, motions: Sequence[Motion]) -> FeatureSpec:
        """Choose feature joints and references from training motions of one skeleton.

        Raises:
            FitError: no motions, or motions of different skeletons.
        """
        return cls.fit_transform(motions)[0]

    @classmethod
    def fit_transform(cls, motions: Sequence[Motion]) -> tuple[FeatureSpec, list[ClipFeatures]]:
        """:meth:`fit`, then :meth:`transform` of every motion, converting rotations once.

        Raises:
            FitError: no motions, or motions of different skeletons.
        """
        if len(motions) == 0:
            raise FitError("no motions to fit features on")
        skel = motions[0].skeleton
        for m in motions[1:]:
            if not m.skeleton.same_topology(skel):
                raise FitError(f"{m.name}: skeleton ({m.skeleton.n_joints} joints, first "
                               f"{list(m.skeleton.names[:3])}) differs from "
                               f"{motions[0].name}'s ({skel.n_joints} joints, first "
                               f"{list(skel.names[:3])})")
        pelvis = pelvis_index(skel, motions[0])
        chain = ancestors(skel, pelvis)[:-1]
        cand = [pelvis] + [j for j in range(skel.n_joints)
                           if j != pelvis and descends_from(skel, j, pelvis)]
        raws = [raw_quaternions(m, pelvis, cand) for m in motions]
        allq = np.concatenate([r[0] for r in raws], axis=0)  # (sum T, len(cand), 4)
        refs = np.stack([quat_mean(allq[:, k]) for k in range(len(cand))])
        rel = quat_mul(_conj(refs)[None], allq)
        vec_norm = np.sqrt(np.einsum("...i,...i->...", rel[..., 1:], rel[..., 1:]))
        angle = 2.0 * np.arctan2(vec_norm, np.abs(rel[..., 0]))
        varying = angle.max(axis=0) > _CONSTANT_TOL
        const = np.tile(np.eye(3), (skel.n_joints, 1, 1))
        for k, j in enumerate(cand):
            if not varying[k]:
                const[j] = quat_to_matrix(refs[k])
        for j in chain:
            rq = np.concatenate([_matrix_to_quat(m.rotations[:, j]) for m in motions])
            const[j] = quat_to_matrix(quat_mean(rq))
        trans = np.mean(np.concatenate([m.translations for m in motions]), axis=0)
        trans[chain] = skel.offsets[chain]
        keep = np.flatnonzero(varying)
        spec = cls(skeleton=skel, pelvis=pelvis,
                   joints=np.asarray([cand[k] for k in keep], dtype=np.int64),
                   references=refs[keep], constant_rotations=const, translations=trans)
        feats = quat_log(rel[:, keep]).reshape(rel.shape[0], -1)
        starts = np.cumsum([0] + [m.n_frames for m in motions])
        clips = [ClipFeatures(name=m.name, features=feats[a:b], root=root, heading=heading,
                              fps=m.fps)
                 for m, (_, heading, root), a, b in zip(motions, raws, starts[:-1], starts[1:],
                                                        strict=True)]
        return spec, clips

    # -- forward and back ---------------------------------------------------------------

    def _check_motion(self, motion: Motion) -> None:
        if not motion.skeleton.same_topology(self.skeleton):
            raise FitError(f"{motion.name}: skeleton ({motion.skeleton.n_joints} joints, "
                           f"first {motion.skeleton.names[:3]}) differs from the model's "
                           f"({self.skeleton.n_joints} joints, first "
                           f"{self.skeleton.names[:3]})")

    def transform(self, motion: Motion) -> ClipFeatures:
        """Features and root path of one motion (see the module docstring).

        Raises:
            FitError: the motion's skeleton is not the spec's.
        """
        self._check_motion(motion)
        q, heading, root = raw_quaternions(motion, self.pelvis, [int(j) for j in self.joints])
        return self._clip(motion, q, heading, root)

    def _clip(self, motion: Motion, q: FloatArray, heading: float,
              root: FloatArray) -> ClipFeatures:
        rel = quat_mul(_conj(self.references)[None], q)
        feats = quat_log(rel).reshape(motion.n_frames, -1)
        return ClipFeatures(name=motion.name, features=feats, root=root, heading=heading,
                            fps=motion.fps)

    def features_of_rotations(self, rotations: ArrayLike) -> FloatArray:
        """Features of poses given as local joint rotations, heading already removed.

        Args:
            rotations: local rotation matrices of every joint, shape (T, J, 3, 3) or
                (J, 3, 3) for one pose; the pelvis's world rotation (through its
                ancestors) is taken as heading-free.

        Returns:
            features [rad], shape (T, D) (or (D,) for one pose).
        """
        r = np.asarray(rotations, dtype=np.float64)
        single = r.ndim == 3
        r = r[None] if single else r
        j = self.skeleton.n_joints
        if r.ndim != 4 or r.shape[1:] != (j, 3, 3):
            raise FitError(f"joint rotations have shape {r.shape}; expected (T, {j}, 3, 3) "
                           f"or ({j}, 3, 3)")
        world = r[:, self.pelvis]
        for a in ancestors(self.skeleton, self.pelvis)[-2::-1]:
            world = r[:, a] @ world
        mats = r[:, self.joints].copy()
        mats[:, self.joints == self.pelvis] = world[:, None]
        rel = quat_mul(_conj(self.references)[None], _matrix_to_quat(mats))
        out = quat_log(rel).reshape(r.shape[0], -1)
        return out[0] if single else out

    def joint_rotations(self, features: ArrayLike) -> FloatArray:
        """Rotation matrices of the feature joints (pelvis in the heading-free world frame).

        Args:
            features: shape (T, D).

        Returns:
            shape (T, n, 3, 3), in :attr:`joints` order.
        """
        x = np.asarray(features, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.n_features:
            raise FitError(f"features have shape {x.shape}; expected (T, {self.n_features})")
        rel = quat_exp(x.reshape(x.shape[0], -1, 3))
        return quat_to_matrix(quat_mul(self.references[None], rel))

    def to_frames(self, features: ArrayLike, root: ArrayLike | None = None,
                  heading: float = 0.0) -> tuple[FloatArray, FloatArray]:
        """Local rotations and translations of every joint from features and a root path.

        Args:
            features: pose features [rad], shape (T, D).
            root: pelvis path in the heading-free frame [skeleton units], shape (T, 3), or
                ``None`` to keep the pelvis at its mean rest translation.
            heading: heading [rad] to put back about the up axis.

        Returns:
            ``(rotations (T, J, 3, 3), translations (T, J, 3))`` for a :class:`Motion`.
        """
        mats = self.joint_rotations(features)
        t = mats.shape[0]
        skel = self.skeleton
        rotations = np.broadcast_to(self.constant_rotations, (t,) + self.constant_rotations.shape)
        rotations = rotations.copy()
        translations = np.broadcast_to(self.translations, (t, skel.n_joints, 3)).copy()
        chain = ancestors(skel, self.pelvis)[:-1]
        above_rot = np.eye(3)
        above_pos = np.zeros(3)
        for j in chain:
            above_pos = above_pos + above_rot @ translations[0, j]
            above_rot = above_rot @ rotations[0, j]
        up = up_forward(skel)[0]
        yaw = axis_rotation(heading, up)
        for k, j in enumerate(self.joints):
            rotations[:, j] = mats[:, k]
        pelvis_world = yaw @ rotations[:, self.pelvis]
        rotations[:, self.pelvis] = above_rot.T @ pelvis_world
        if root is not None:
            path = np.asarray(root, dtype=np.float64)
            if path.shape != (t, 3):
                raise FitError(f"root path has shape {path.shape}; expected ({t}, 3)")
            world = path @ yaw.T
            translations[:, self.pelvis] = (world - above_pos) @ above_rot
        return rotations, translations

    def to_motion(self, features: ArrayLike, fps: float, root: ArrayLike | None = None,
                  heading: float = 0.0, name: str = "<synthesized>") -> Motion:
        """A :class:`Motion` from features (see :meth:`to_frames`)."""
        rotations, translations = self.to_frames(features, root, heading)
        return Motion(self.skeleton, rotations, translations, float(fps), name)

    # -- files --------------------------------------------------------------------------

    def to_arrays(self) -> dict[str, NDArray[Any]]:
        """Plain arrays (numbers and unicode strings) describing the spec and skeleton."""
        sk = self.skeleton
        ends = sorted(sk.end_sites)
        return {
            "skel_names": np.asarray(sk.names, dtype=str),
            "skel_parents": sk.parents,
            "skel_offsets": sk.offsets,
            "skel_rotation_orders": np.asarray(sk.rotation_orders, dtype=str),
            "skel_position_channels": np.asarray(sk.position_channels, dtype=str),
            "skel_channel_layout": np.asarray([" ".join(c) for c in sk.channel_layout],
                                              dtype=str),
            "skel_end_site_joints": np.asarray(ends, dtype=np.int64),
            "skel_end_site_offsets": np.asarray([sk.end_sites[j] for j in ends],
                                                dtype=np.float64).reshape(-1, 3),
            "skel_up_axis": np.asarray(sk.up_axis),
            "skel_unit_m": np.asarray(sk.unit_m),
            "feat_pelvis": np.asarray(self.pelvis, dtype=np.int64),
            "feat_joints": self.joints,
            "feat_references": self.references,
            "feat_constant_rotations": self.constant_rotations,
            "feat_translations": self.translations,
        }

    @classmethod
    def from_arrays(cls, data: Any) -> FeatureSpec:
        """Rebuild a spec from :meth:`to_arrays` output (or an opened ``.npz``).

        Raises:
            ModelFileError: a field is missing or inconsistent.
        """
        try:
            names = tuple(str(s) for s in data["skel_names"])
            layout = tuple(tuple(str(s).split()) for s in data["skel_channel_layout"])
            ends = {int(j): np.asarray(o, dtype=np.float64) for j, o in
                    zip(data["skel_end_site_joints"], data["skel_end_site_offsets"],
                        strict=True)}
            skel = Skeleton(
                names=names, parents=np.asarray(data["skel_parents"], dtype=np.int64),
                offsets=np.asarray(data["skel_offsets"], dtype=np.float64),
                rotation_orders=tuple(str(s) for s in data["skel_rotation_orders"]),
                position_channels=tuple(str(s) for s in data["skel_position_channels"]),
                channel_layout=layout, end_sites=ends,
                up_axis=str(np.asarray(data["skel_up_axis"]).item()),
                unit_m=float(np.asarray(data["skel_unit_m"]).item()))
            spec = cls(skeleton=skel, pelvis=int(np.asarray(data["feat_pelvis"]).item()),
                       joints=np.asarray(data["feat_joints"], dtype=np.int64),
                       references=np.asarray(data["feat_references"], dtype=np.float64),
                       constant_rotations=np.asarray(data["feat_constant_rotations"],
                                                     dtype=np.float64),
                       translations=np.asarray(data["feat_translations"], dtype=np.float64))
        except KeyError as exc:
            raise ModelFileError(f"feature description lacks field {exc}") from exc
        except (ValueError, TypeError) as exc:
            raise ModelFileError(f"feature description is invalid: {exc}") from exc
        j = skel.n_joints
        n = spec.joints.shape[0]
        if (spec.references.shape != (n, 4) or spec.constant_rotations.shape != (j, 3, 3)
                or spec.translations.shape != (j, 3) or not 0 <= spec.pelvis < j
                or np.any(spec.joints < 0) or np.any(spec.joints >= j)):
            raise ModelFileError("feature description arrays disagree with the skeleton "
                                 f"({j} joints, {n} feature joints)")
        return spec
