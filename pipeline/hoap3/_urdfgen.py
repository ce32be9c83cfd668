"""Generate the HOAP-3 upper-body URDF (and the teacher's human arm) from the published facts.

``configs/robots/hoap3_upper.urdf`` is the output of :func:`hoap3_urdf_text` (a test keeps the
shipped file and this generator in step; regenerate with
``python -m emoreact.pipeline.hoap3._urdfgen > configs/robots/hoap3_upper.urdf``).

Conventions (facts/hoap3.md, [M] §6.1): torso frame x forward, y left, z up, origin on the
waist-pitch axis. Every link frame is parallel to the torso frame at q = 0, when the arms point
straight forward. Shoulder pitch turns about +y (so +90° hangs the arm down), shoulder roll about
+z of the pitched frame (left +: outward), shoulder yaw about the upper-arm axis +x, elbow about +y
(negative = flexion, which lifts the forearm of a forward arm and swings a hanging one forward).

Sources: [M] Fujitsu HOAP-3 Instruction Manual (Tables 6.1-2, 6.4-1, 6.5-1); [S] Fujitsu mass
property sheet (``facts/hoap3_mass_properties.txt``: kg, CoG in mm, inertia at the CoG in kg·mm²,
each in the link's DH frame). The DH frames are not published, so the sheet's vectors are rotated
into the URDF link frames by the proper rotations below (estimate: chosen so that the long principal
axis and the CoG offset of the upper arm and forearm lie along the arm, as the sheet's numbers
show), and the shoulder-yaw link's sheet values are taken about the elbow, where the DH
convention puts that link's frame (the yaw axis meets the elbow axis there); this gives the
largest static shoulder torque of about 0.69 N m quoted in facts/hoap3.md. The head and torso
placements are estimates (marked ESTIMATE in the file).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["hoap3_urdf_text", "human_arm_urdf_text", "ARM_JOINTS", "HEAD_JOINTS"]

ARM_JOINTS = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow")
HEAD_JOINTS = ("head_yaw", "head_pitch")

# DH frame -> URDF link frame rotations (see module docstring).
_R_ID = np.eye(3)
_R_UPPER = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # (x,y,z) -> (-y, x, z)
_R_FORE = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])   # (x,y,z) -> (y, -x, z)

# [S] sheet: (mass kg, CoG mm, inertia tensor kg mm^2 (full, symmetric, as printed: Ixx, -Ixy, ...))
# The sheet prints the matrix [[Ixx, -Ixy, -Ixz], ...], i.e. the inertia tensor itself.
_SHEET = {
    "LARM1": (0.210, (-3.64197e-02, 6.64174e00, -6.34825e00),
              ((8.66760e01, 8.54331e-02, 2.13651e-01), (8.54331e-02, 6.69975e01, -3.14870e00),
               (2.13651e-01, -3.14870e00, 7.29706e01))),
    "LARM2": (0.234, (7.47218e-01, -4.63619e01, -3.77403e00),
              ((1.90701e02, -4.53865e00, 4.72738e-01), (-4.53865e00, 9.55349e01, 1.08196e01),
               (4.72738e-01, 1.08196e01, 1.67377e02))),
    "LARM3": (0.1965, (-2.70991e00, 1.60227e00, -2.09019e00),
              ((6.51094e01, 1.24947e-01, 1.66316e00), (1.24947e-01, 5.30426e01, -5.66321e-01),
               (1.66316e00, -5.66321e-01, 6.81049e01))),
    "LARM4": (0.216, (9.62091e-01, 6.64766e01, 5.58629e-01),
              ((3.59070e02, -7.34962e-01, -7.26630e-01), (-7.34962e-01, 1.03303e02, -2.22301e01),
               (-7.26630e-01, -2.22301e01, 3.35228e02))),
    "RARM1": (0.210, (8.28367e-02, 6.66808e00, 6.34824e00),
              ((8.66688e01, 6.58521e-02, -5.21141e-01), (6.58521e-02, 6.69963e01, 3.24962e00),
               (-5.21141e-01, 3.24962e00, 7.29623e01))),
    "RARM2": (0.234, (-6.57560e-01, -4.63848e01, -3.77395e00),
              ((1.90208e02, 4.38002e00, -1.91098e-01), (4.38002e00, 9.55647e01, 1.09480e01),
               (-1.91098e-01, 1.09480e01, 1.66913e02))),
    "RARM3": (0.1965, (-2.72189e00, -1.60245e00, -2.20452e00),
              ((6.49972e01, -1.21159e-01, 1.21288e00), (-1.21159e-01, 5.29142e01, 6.02001e-01),
               (1.21288e00, 6.02001e-01, 6.80659e01))),
    "RARM4": (0.216, (1.00237e00, 6.64225e01, -6.15512e-01),
              ((3.60567e02, -4.53239e-01, 8.95113e-01), (-4.53239e-01, 1.03381e02, 2.20497e01),
               (8.95113e-01, 2.20497e01, 3.36596e02))),
    "HEAD1": (0.071, (5.39731e00, -1.58067e00, 5.64034e01),
              ((6.90569e01, 1.08546e00, -9.83691e00), (1.08546e00, 6.41244e01, 5.08942e00),
               (-9.83691e00, 5.08942e00, 3.33541e01))),
    "HEAD2": (0.412, (-1.03952e00, -5.17985e00, 1.82267e-02),
              ((5.52356e02, 7.77318e00, 3.17868e00), (7.77318e00, 7.32140e02, 4.57784e-01),
               (3.17868e00, 4.57784e-01, 6.82132e02))),
    # BODY_JOINT[1] with CPU, wireless LAN and battery loaded (the configuration that walks).
    "BODY1": (3.26, (-4.94890e01, 8.92912e-01, 8.41741e01),
              ((1.21947e04, 2.95479e02, 6.84001e02), (2.95479e02, 1.75644e04, 1.45795e02),
               (6.84001e02, 1.45795e02, 1.56708e04))),
    "BODY2": (0.417, (-3.22707e01, 1.11375e01, -3.29172e-01),
              ((6.60777e02, 6.74647e00, 4.93444e00), (6.74647e00, 6.42117e02, -1.51777e00),
               (4.93444e00, -1.51777e00, 1.70178e02))),
}

_SHEET_LINE = {"LARM1": 193, "LARM2": 205, "LARM3": 217, "LARM4": 229, "RARM1": 73, "RARM2": 85,
               "RARM3": 97, "RARM4": 109, "HEAD1": 289, "HEAD2": 301, "BODY1": 241, "BODY2": 277}

# [M] Table 6.4-1, degrees (DH angles; this model's zero is the manual's zero).
_RANGES_DEG = {
    ("left", "shoulder_pitch"): (-91.0, 151.0), ("right", "shoulder_pitch"): (-91.0, 151.0),
    ("left", "shoulder_roll"): (-1.0, 96.0), ("right", "shoulder_roll"): (-96.0, 1.0),
    ("left", "shoulder_yaw"): (-91.0, 91.0), ("right", "shoulder_yaw"): (-91.0, 91.0),
    ("left", "elbow"): (-115.0, 1.0), ("right", "elbow"): (-115.0, 1.0),
    ("head", "head_yaw"): (-60.0, 60.0), ("head", "head_pitch"): (-45.0, 15.0),
}
_AXES = {"shoulder_pitch": "0 1 0", "shoulder_roll": "0 0 1", "shoulder_yaw": "1 0 0",
         "elbow": "0 1 0", "head_yaw": "0 0 1", "head_pitch": "0 -1 0"}

SHOULDER_XYZ = (-0.035, 0.111, 0.125)  # [M] Table 6.1-2, from the waist-pitch axis, m
UPPER_ARM = 0.111                       # [M] ARM_LINK2 shoulder -> elbow, m
FOREARM = 0.171                         # [M] ARM_LINK3 elbow -> hand, m
HEAD_YAW_XYZ = (-0.035, 0.0, 0.165)     # ESTIMATE: above the shoulder line, on the midplane
HEAD_PITCH_Z = 0.060                    # ESTIMATE: pitch axis above the yaw joint (HEAD1 CoG 56 mm)
VELOCITY_LIMIT = 272.7 * math.pi / 180  # ESTIMATE: 57 pulse/ms / 0.209 pulse/ms per deg/s ([M])
ARM_TORQUE = (1.5, 3.0)                 # [M] Table 6.5-1 TYPE-2 DC servo: average, peak N m
HEAD_TORQUE = (0.87, 1.12)              # [M] Table 6.5-1 RC servo: average, peak N m


def _fmt(x: float) -> str:
    return f"{x:.9g}"


def _inertial(key: str, rot: np.ndarray, note: str = "", origin: float = 0.0) -> str:
    mass, com_mm, inertia = _SHEET[key]
    com = rot @ (np.asarray(com_mm) * 1e-3) + np.array([origin, 0.0, 0.0])
    i_mat = rot @ (np.asarray(inertia) * 1e-6) @ rot.T
    cite = f"[S] line {_SHEET_LINE[key]} ({key})"
    if rot is not _R_ID:
        cite += "; DH->link rotation ESTIMATE"
    if origin:
        cite += f"; DH frame origin {origin:g} m along the link (at the elbow)"
    if note:
        cite += f"; {note}"
    return (
        f"    <inertial> <!-- {cite} -->\n"
        f"      <origin xyz=\"{_fmt(com[0])} {_fmt(com[1])} {_fmt(com[2])}\" rpy=\"0 0 0\"/>\n"
        f"      <mass value=\"{_fmt(mass)}\"/>\n"
        f"      <inertia ixx=\"{_fmt(i_mat[0, 0])}\" ixy=\"{_fmt(i_mat[0, 1])}\" "
        f"ixz=\"{_fmt(i_mat[0, 2])}\" iyy=\"{_fmt(i_mat[1, 1])}\" iyz=\"{_fmt(i_mat[1, 2])}\" "
        f"izz=\"{_fmt(i_mat[2, 2])}\"/>\n"
        f"    </inertial>\n"
    )


def _joint(name: str, parent: str, child: str, xyz: tuple[float, float, float], axis: str,
           lo_deg: float, hi_deg: float, torque: tuple[float, float], cite_xyz: str) -> str:
    lo, hi = math.radians(lo_deg), math.radians(hi_deg)
    avg, peak = torque
    return (
        f"  <joint name=\"{name}\" type=\"revolute\">\n"
        f"    <!-- origin: {cite_xyz}; range {lo_deg:g}..{hi_deg:g} deg: [M] Table 6.4-1; "
        f"effort = peak torque {peak:g} N m (average rating {avg:g} N m in <rating>): "
        f"[M] Table 6.5-1; velocity: ESTIMATE from [M] velocity-limit command -->\n"
        f"    <parent link=\"{parent}\"/>\n    <child link=\"{child}\"/>\n"
        f"    <origin xyz=\"{_fmt(xyz[0])} {_fmt(xyz[1])} {_fmt(xyz[2])}\" rpy=\"0 0 0\"/>\n"
        f"    <axis xyz=\"{axis}\"/>\n"
        f"    <limit lower=\"{_fmt(lo)}\" upper=\"{_fmt(hi)}\" effort=\"{_fmt(peak)}\" "
        f"velocity=\"{_fmt(VELOCITY_LIMIT)}\"/>\n"
        f"    <rating average=\"{_fmt(avg)}\" peak=\"{_fmt(peak)}\"/>\n"
        f"  </joint>\n"
    )


def _massless_link(name: str, comment: str = "") -> str:
    c = f" <!-- {comment} -->" if comment else ""
    return f"  <link name=\"{name}\"/>{c}\n"


def _arm(side: str, parent: str, shoulder: tuple[float, float, float], upper: float,
         forearm: float, with_inertia: bool, human_mass: float | None = None) -> str:
    pre = side[0]
    key = "LARM" if side == "left" else "RARM"
    links = [f"{pre}_shoulder_pitch_link", f"{pre}_shoulder_roll_link", f"{pre}_shoulder_yaw_link",
             f"{pre}_elbow_link"]
    rots = [_R_ID, _R_UPPER, _R_ID, _R_FORE]
    # Where each link's DH frame sits in its URDF frame: DH puts frame 3 where the yaw axis meets
    # the elbow axis, i.e. at the elbow, so the yaw link's mass (its motor) is near the elbow.
    dh_origin = [0.0, 0.0, upper, 0.0]
    origins = [shoulder, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (upper, 0.0, 0.0)]
    cites = ["shoulder x,y,z [M] Table 6.1-2", "coincident with pitch axis [M] Fig. 6.1",
             "coincident with pitch axis [M] Fig. 6.1", "ARM_LINK2 = 0.111 m [M] Table 6.1-2"]
    out = []
    prev = parent
    for k, jname in enumerate(ARM_JOINTS):
        lo, hi = _RANGES_DEG[(side, jname)]
        if not with_inertia:
            cites[k] = "human arm model"
        out.append(_joint(f"{pre}_{jname}", prev, links[k], origins[k], _AXES[jname], lo, hi,
                          ARM_TORQUE, cites[k]))
        if with_inertia:
            out.append(f"  <link name=\"{links[k]}\">\n"
                       + _inertial(f"{key}{k + 1}", rots[k], origin=dh_origin[k])
                       + "  </link>\n")
        else:
            m = 0.1 if human_mass is None else human_mass
            out.append(
                f"  <link name=\"{links[k]}\">\n    <inertial>\n      <mass value=\"{m:g}\"/>\n"
                f"      <inertia ixx=\"1e-4\" ixy=\"0\" ixz=\"0\" iyy=\"1e-4\" iyz=\"0\" izz=\"1e-4\"/>"
                f"\n    </inertial>\n  </link>\n")
        prev = links[k]
    hand_note = ("ARM_LINK3 = 0.171 m [M] Table 6.1-2; the hand's mass is in the elbow link [S]"
                 if with_inertia else "human forearm")
    out.append(f"  <joint name=\"{pre}_hand_fixed\" type=\"fixed\"> <!-- {hand_note} -->\n"
               f"    <parent link=\"{prev}\"/>\n    <child link=\"{pre}_hand\"/>\n"
               f"    <origin xyz=\"{_fmt(forearm)} 0 0\" rpy=\"0 0 0\"/>\n  </joint>\n")
    out.append(_massless_link(f"{pre}_hand"))
    return "".join(out)


def hoap3_urdf_text() -> str:
    """The HOAP-3 upper-body URDF: fixed torso, two 4-DOF arms, 2-DOF head (yaw, pitch).

    Returns
    -------
    str
        URDF XML; every number carries its source in a comment, estimates are marked.
    """
    parts = [
        "<?xml version=\"1.0\"?>\n",
        "<!-- HOAP-3 upper body for emoreact: GENERATED by emoreact.pipeline.hoap3._urdfgen; "
        "do not edit by hand.\n"
        "     Sources: [M] Fujitsu HOAP-3 Instruction Manual P1PW09133-A001 (2006), Tables 6.1-1, "
        "6.1-2, 6.4-1, 6.5-1;\n"
        "     [S] Fujitsu HOAP-3 MassProperty sheet (text dump facts/hoap3_mass_properties.txt, "
        "line numbers cited).\n"
        "     Frames: x forward, y left, z up; q = 0 arms straight forward; shoulder pitch +90 deg "
        "hangs the arm down;\n"
        "     left roll + outward (right mirrored); elbow flexion negative. Head pitch: negative "
        "looks down (sign ESTIMATE).\n"
        "     Head roll is omitted (optional in the issue). Legs are not modelled; the torso is "
        "fixed. -->\n",
        "<robot name=\"hoap3_upper\">\n",
        "  <link name=\"torso\">\n",
        _inertial("BODY1", _R_ID, "frame = waist-pitch axis ESTIMATE; fixed, does not load joints"),
        "  </link>\n",
        "  <joint name=\"torso_body2_fixed\" type=\"fixed\"> <!-- BODY_JOINT[2] link, placement "
        "ESTIMATE (fixed: no effect on joint torques) -->\n"
        "    <parent link=\"torso\"/>\n    <child link=\"torso_body2\"/>\n"
        "    <origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>\n  </joint>\n",
        "  <link name=\"torso_body2\">\n", _inertial("BODY2", _R_ID), "  </link>\n",
    ]
    parts.append(_arm("left", "torso", SHOULDER_XYZ, UPPER_ARM, FOREARM, True))
    right = (SHOULDER_XYZ[0], -SHOULDER_XYZ[1], SHOULDER_XYZ[2])
    parts.append(_arm("right", "torso", right, UPPER_ARM, FOREARM, True))
    lo, hi = _RANGES_DEG[("head", "head_yaw")]
    parts.append(_joint("head_yaw", "torso", "head_yaw_link", HEAD_YAW_XYZ, _AXES["head_yaw"], lo,
                        hi, HEAD_TORQUE, "ESTIMATE (not in [M] Table 6.1-2)"))
    parts.append("  <link name=\"head_yaw_link\">\n" + _inertial("HEAD1", _R_ID) + "  </link>\n")
    lo, hi = _RANGES_DEG[("head", "head_pitch")]
    parts.append(_joint("head_pitch", "head_yaw_link", "head_pitch_link", (0.0, 0.0, HEAD_PITCH_Z),
                        _AXES["head_pitch"], lo, hi, HEAD_TORQUE, "ESTIMATE"))
    parts.append("  <link name=\"head_pitch_link\">\n" + _inertial("HEAD2", _R_ID) + "  </link>\n")
    parts.append("  <joint name=\"head_camera_fixed\" type=\"fixed\"> <!-- face point for plots, "
                 "ESTIMATE -->\n    <parent link=\"head_pitch_link\"/>\n"
                 "    <child link=\"head_face\"/>\n    <origin xyz=\"0.06 0 0.02\" rpy=\"0 0 0\"/>\n"
                 "  </joint>\n")
    parts.append(_massless_link("head_face"))
    parts.append("</robot>\n")
    return "".join(parts)


def human_arm_urdf_text(upper_arm: float, forearm: float, shoulder_half_width: float = 0.18,
                        shoulder_height: float = 0.45) -> str:
    """A human teacher with the HOAP-3's arm structure (seed §6.A: "the same model as the HOAP arm").

    Parameters
    ----------
    upper_arm, forearm : float
        Shoulder-elbow and elbow-hand(tag) lengths, m.
    shoulder_half_width, shoulder_height : float
        Shoulder position relative to the teacher's trunk origin, m.

    Returns
    -------
    str
        URDF XML with joints ``l_*``/``r_*`` named like the robot's; nominal masses (kinematics
        only). Ranges are the human's, wider than the robot's.
    """
    parts = ["<?xml version=\"1.0\"?>\n<robot name=\"human_teacher\">\n",
             "  <link name=\"torso\"/>\n"]
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        parts.append(_arm(side, "torso", (0.0, sgn * shoulder_half_width, shoulder_height),
                          upper_arm, forearm, False))
    parts.append("</robot>\n")
    text = "".join(parts)
    # Human joints are not bounded by the robot's servo ranges.
    for (side, jname), (lo, hi) in _RANGES_DEG.items():
        if side == "head":
            continue
        old = f"lower=\"{_fmt(math.radians(lo))}\" upper=\"{_fmt(math.radians(hi))}\""
        text = text.replace(old, "lower=\"-3.14159\" upper=\"3.14159\"")
    return text


if __name__ == "__main__":  # pragma: no cover
    import sys

    sys.stdout.write(hoap3_urdf_text())
