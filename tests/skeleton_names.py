"""Clips renamed into the naming of other mocap tools, for the role-detection tests.

A clip of a known skeleton (the built-in one, Bandai-Namco's, CMU's 3ds Max release) has
every joint given a *part* (pelvis, hip, clavicle, a zero-length helper, a finger...) and
is renamed by writing each part in another tool's naming: Mixamo, CMU MotionBuilder, CMU
3ds Max, Bandai, Xsens MVN, Rokoko, Perception Neuron, Truebones (3ds Max Biped), LAFAN1,
SMPL (``L_Hip`` and ``left_hip``), Blender/Rigify, MotionBuilder HumanIK (``Character1_``),
and meaningless names (``j00``, ``j01``, ...). The hierarchy, offsets and frames stay the
same, so a renamed clip must retarget exactly as the original.
"""

from __future__ import annotations

import dataclasses

from fpca_robot.motion.motion import Motion

PARTS = ("root pelvis hipjoint hip knee ankle toe lowerback spine chest lowerneck neck head "
         "clavicle shoulder elbow wrist hand fingers thumb").split()

# One name per part, "|"-separated in PARTS order; {Left} {L} {l} {left} stand for the side.
_NAMING = {
    "mixamo": "mixamorig:Root|mixamorig:Hips|mixamorig:{Left}UpLegRoll|mixamorig:{Left}UpLeg|"
              "mixamorig:{Left}Leg|mixamorig:{Left}Foot|mixamorig:{Left}ToeBase|"
              "mixamorig:SpineRoot|mixamorig:Spine|mixamorig:Spine2|mixamorig:NeckBase|"
              "mixamorig:Neck|mixamorig:Head|mixamorig:{Left}Shoulder|mixamorig:{Left}Arm|"
              "mixamorig:{Left}ForeArm|mixamorig:{Left}Hand|mixamorig:{Left}HandRoll|"
              "mixamorig:{Left}HandIndex1|mixamorig:{Left}HandThumb1",
    "cmu_motionbuilder": "Root|Hips|{L}HipJoint|{Left}UpLeg|{Left}Leg|{Left}Foot|"
                         "{Left}ToeBase|LowerBack|Spine|Spine1|Neck|Neck1|Head|"
                         "{Left}Shoulder|{Left}Arm|{Left}ForeArm|{Left}Hand|{Left}FingerBase|"
                         "{Left}HandIndex1|{L}Thumb",
    "cmu_3dsmax": "Root|Hips|{L}HipJoint|{Left}Hip|{Left}Knee|{Left}Ankle|{Left}Toe|lowerback|"
                  "Chest|Chest2|lowerneck|Neck|Head|{Left}Collar|{Left}Shoulder|{Left}Elbow|"
                  "{Left}Wrist|{l}hand|{L}Fingers|{L}Thumb",
    "bandai": "joint_Root|Hips|HipJoint_{L}|UpperLeg_{L}|LowerLeg_{L}|Foot_{L}|Toes_{L}|"
              "LowerBack|Spine|Chest|LowerNeck|Neck|Head|Shoulder_{L}|UpperArm_{L}|"
              "LowerArm_{L}|Hand_{L}|Palm_{L}|Index_{L}|Thumb_{L}",
    "xsens_mvn": "Root|Pelvis|{Left}HipHelper|{Left}UpperLeg|{Left}LowerLeg|{Left}Foot|"
                 "{Left}Toe|L5|L3|T8|T1|Neck|Head|{Left}Shoulder|{Left}UpperArm|"
                 "{Left}ForeArm|{Left}Hand|{Left}Palm|{Left}Index1|{Left}Thumb1",
    "rokoko": "Root|Hips|{Left}HipHelper|{Left}Thigh|{Left}Shin|{Left}Foot|{Left}Toe|Spine1|"
              "Spine2|Spine4|NeckBase|Neck|Head|{Left}Shoulder|{Left}Arm|{Left}ForeArm|"
              "{Left}Hand|{Left}HandBase|{Left}IndexProximal|{Left}ThumbProximal",
    "perception_neuron": "Root|Hips|{Left}HipHelper|{Left}UpLeg|{Left}Leg|{Left}Foot|"
                         "{Left}ToeBase|Spine|Spine1|Spine3|Neck|Neck1|Head|{Left}Shoulder|"
                         "{Left}Arm|{Left}ForeArm|{Left}Hand|{Left}InHandIndex|"
                         "{Left}HandIndex1|{Left}HandThumb1",
    "truebones": "Bip01|Bip01 Pelvis|Bip01 {L} HipHelper|Bip01 {L} Thigh|Bip01 {L} Calf|"
                 "Bip01 {L} Foot|Bip01 {L} Toe0|Bip01 Spine|Bip01 Spine1|Bip01 Spine2|"
                 "Bip01 Neck|Bip01 Neck1|Bip01 Head|Bip01 {L} Clavicle|Bip01 {L} UpperArm|"
                 "Bip01 {L} Forearm|Bip01 {L} Hand|Bip01 {L} HandNub|Bip01 {L} Finger1|"
                 "Bip01 {L} Finger0",
    "lafan1": "Root|Hips|{Left}HipHelper|{Left}UpLeg|{Left}Leg|{Left}Foot|{Left}Toe|SpineRoot|"
              "Spine|Spine2|NeckBase|Neck|Head|{Left}Shoulder|{Left}Arm|{Left}ForeArm|"
              "{Left}Hand|{Left}HandEnd|{Left}HandIndex1|{Left}HandThumb1",
    "smpl": "root|Pelvis|{L}_HipHelper|{L}_Hip|{L}_Knee|{L}_Ankle|{L}_Foot|Spine0|Spine1|"
            "Spine3|Neck0|Neck|Head|{L}_Collar|{L}_Shoulder|{L}_Elbow|{L}_Wrist|{L}_Hand|"
            "{L}_Index1|{L}_Thumb1",
    "smpl_lower": "root|pelvis|{left}_hip_helper|{left}_hip|{left}_knee|{left}_ankle|"
                  "{left}_foot|spine0|spine1|spine3|neck0|neck|head|{left}_collar|"
                  "{left}_shoulder|{left}_elbow|{left}_wrist|{left}_hand|{left}_index1|"
                  "{left}_thumb1",
    "blender": "root|pelvis|thigh_helper.{L}|thigh.{L}|shin.{L}|foot.{L}|toe.{L}|spine.000|"
               "spine|chest|neck.000|neck|head|shoulder.{L}|upper_arm.{L}|forearm.{L}|"
               "hand.{L}|palm.{L}|f_index.01.{L}|thumb.01.{L}",
    "humanik": "Character1_Reference|Character1_Hips|Character1_{Left}HipHelper|"
               "Character1_{Left}UpLeg|Character1_{Left}Leg|Character1_{Left}Foot|"
               "Character1_{Left}ToeBase|Character1_SpineBase|Character1_Spine|"
               "Character1_Spine1|Character1_NeckBase|Character1_Neck|Character1_Head|"
               "Character1_{Left}Shoulder|Character1_{Left}Arm|Character1_{Left}ForeArm|"
               "Character1_{Left}Hand|Character1_{Left}HandEnd|Character1_{Left}HandIndex1|"
               "Character1_{Left}HandThumb1",
}
CONVENTIONS = tuple(_NAMING)
"""Every naming the tests rename into (besides meaningless names)."""

MEANINGLESS = "meaningless"

# The parts of the source skeletons' joints: name template -> part.
_SOURCES = {
    "builtin": {"Hips": "pelvis", "Spine": "spine", "Chest": "chest", "Neck": "neck",
                "Head": "head", "{Left}Shoulder": "clavicle", "{Left}Arm": "shoulder",
                "{Left}ForeArm": "elbow", "{Left}Hand": "wrist", "{Left}UpLeg": "hip",
                "{Left}Leg": "knee", "{Left}Foot": "ankle", "{Left}Toe": "toe"},
    "bandai": {"joint_Root": "root", "Hips": "pelvis", "Spine": "spine", "Chest": "chest",
               "Neck": "neck", "Head": "head", "Shoulder_{L}": "clavicle",
               "UpperArm_{L}": "shoulder", "LowerArm_{L}": "elbow", "Hand_{L}": "wrist",
               "UpperLeg_{L}": "hip", "LowerLeg_{L}": "knee", "Foot_{L}": "ankle",
               "Toes_{L}": "toe"},
    "cmu": {"Hips": "pelvis", "lowerback": "lowerback", "Chest": "spine", "Chest2": "chest",
            "lowerneck": "lowerneck", "Neck": "neck", "Head": "head",
            "{L}HipJoint": "hipjoint", "{Left}Hip": "hip", "{Left}Knee": "knee",
            "{Left}Ankle": "ankle", "{Left}Toe": "toe", "{Left}Collar": "clavicle",
            "{Left}Shoulder": "shoulder", "{Left}Elbow": "elbow", "{Left}Wrist": "wrist",
            "{l}hand": "hand", "{L}Fingers": "fingers", "{L}Thumb": "thumb"},
}

_SIDE_FORMS = {"l": {"Left": "Left", "L": "L", "l": "l", "left": "left"},
               "r": {"Left": "Right", "L": "R", "l": "r", "left": "right"}}


def _parts(source: str) -> dict[str, tuple[str, str | None]]:
    """``{joint name: (part, side)}`` of a source skeleton."""
    out: dict[str, tuple[str, str | None]] = {}
    for template, part in _SOURCES[source].items():
        if "{" not in template:
            out[template] = (part, None)
        else:
            for side, forms in _SIDE_FORMS.items():
                out[template.format(**forms)] = (part, side)
    return out


def renamed(motion: Motion, source: str, naming: str) -> Motion:
    """``motion`` (of skeleton ``source``: builtin, bandai or cmu) in another naming.

    Only the joint names change; the clip's name gets ``@naming`` appended.
    """
    names = motion.skeleton.names
    if naming == MEANINGLESS:
        new = tuple(f"j{i:02d}" for i in range(len(names)))
    else:
        parts = _parts(source)
        table = dict(zip(PARTS, _NAMING[naming].split("|"), strict=True))
        new = tuple(table[parts[n][0]].format(**_SIDE_FORMS[parts[n][1] or "l"])
                    for n in names)
    assert len(set(new)) == len(new), f"{naming}: names repeat"
    skeleton = dataclasses.replace(motion.skeleton, names=new)
    return Motion(skeleton, motion.rotations, motion.translations, motion.fps,
                  f"{motion.name}@{naming}")
