#!/usr/bin/env python3
"""Builds the URDF files under robots/ from the public robot descriptions.

Usage: python3 robots/build_urdfs.py [SOURCE_DIR]

SOURCE_DIR defaults to ../shared/data/robots relative to the repository root (the folder of
unchanged upstream URDFs, see its README). The output files are committed; run this only to
regenerate them after changing this script. It needs nothing beyond the Python standard library.

What it keeps from each upstream file: links with their inertials and primitive collision shapes
(box, cylinder, sphere), joints with origins, axes, limits and dynamics. What it drops: visuals and
materials (they point at mesh files that are not shipped), mesh collision geometry, <gazebo>,
<transmission>, Drake-only elements and attributes (drake:*, <self_collision_checking>). Drake's
<frame> elements become massless links attached by a fixed joint named <frame>_frame, so every
parser (urdf-rs, urdfdom/Pinocchio, k) sees the same frames.

dual_arm is assembled here: a pedestal, a torso on a yaw joint, two iiwa14 arms (kinematics,
limits and inertials of the iiwa14 file, link names prefixed left_/right_) and two parallel-jaw
grippers. The pedestal, torso and gripper dimensions and masses are this project's design, not
taken from any upstream file.
"""

import copy
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "robots"


def strip_namespaced(elem):
    """Removes namespaced (drake:) attributes and child elements, recursively."""
    for key in [k for k in elem.attrib if k.startswith("{")]:
        del elem.attrib[key]
    for child in list(elem):
        if isinstance(child.tag, str) and child.tag.startswith("{"):
            elem.remove(child)
        else:
            strip_namespaced(child)


def trim(robot):
    """Keeps kinematics, inertials and primitive collisions; see the module docstring."""
    strip_namespaced(robot)
    for child in list(robot):
        if child.tag in ("gazebo", "transmission", "material"):
            robot.remove(child)
    for link in robot.findall("link"):
        for child in list(link):
            if child.tag in ("visual", "self_collision_checking"):
                link.remove(child)
            elif child.tag == "collision" and child.find("geometry/mesh") is not None:
                link.remove(child)
    for joint in robot.findall("joint"):
        # <axis> on a fixed joint means nothing; drop it so the file reads plainly.
        if joint.get("type") == "fixed":
            for axis in joint.findall("axis"):
                joint.remove(axis)
    frames = robot.findall("frame")
    for frame in frames:
        robot.remove(frame)
    for frame in frames:
        name = frame.get("name")
        ET.SubElement(robot, "link", name=name)
        joint = ET.SubElement(robot, "joint", name=f"{name}_frame", type="fixed")
        ET.SubElement(
            joint, "origin", xyz=frame.get("xyz", "0 0 0"), rpy=frame.get("rpy", "0 0 0")
        )
        ET.SubElement(joint, "parent", link=frame.get("link"))
        ET.SubElement(joint, "child", link=name)
    return robot


def write(robot, path, header):
    ET.indent(robot, space="  ")
    body = ET.tostring(robot, encoding="unicode")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'<?xml version="1.0"?>\n<!-- {header} -->\n{body}\n')
    print(f"wrote {path.relative_to(ROOT)}")


def load(src, rel):
    return trim(ET.parse(src / rel).getroot())


def inertial(parent, mass, xyz, ixx, iyy, izz):
    inert = ET.SubElement(parent, "inertial")
    ET.SubElement(inert, "origin", xyz=xyz, rpy="0 0 0")
    ET.SubElement(inert, "mass", value=f"{mass}")
    ET.SubElement(
        inert, "inertia", ixx=f"{ixx}", ixy="0", ixz="0", iyy=f"{iyy}", iyz="0", izz=f"{izz}"
    )


def box_link(robot, name, mass, size, xyz):
    """A link whose inertia is that of a solid box of `size` centred at `xyz`."""
    x, y, z = size
    link = ET.SubElement(robot, "link", name=name)
    inertial(
        link,
        mass,
        xyz,
        round(mass * (y * y + z * z) / 12, 6),
        round(mass * (x * x + z * z) / 12, 6),
        round(mass * (x * x + y * y) / 12, 6),
    )
    col = ET.SubElement(link, "collision")
    ET.SubElement(col, "origin", xyz=xyz, rpy="0 0 0")
    geom = ET.SubElement(col, "geometry")
    ET.SubElement(geom, "box", size=f"{x} {y} {z}")
    return link


def joint(robot, name, kind, parent, child, xyz, rpy="0 0 0", axis=None, limit=None):
    j = ET.SubElement(robot, "joint", name=name, type=kind)
    ET.SubElement(j, "origin", xyz=xyz, rpy=rpy)
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    if axis is not None:
        ET.SubElement(j, "axis", xyz=axis)
    if limit is not None:
        lower, upper, effort, velocity = limit
        ET.SubElement(
            j, "limit", lower=f"{lower}", upper=f"{upper}", effort=f"{effort}",
            velocity=f"{velocity}",
        )
    return j


def prefixed_arm(iiwa, prefix):
    """The iiwa14 links and joints (everything except its `base` link) renamed with prefix."""
    elems = []
    for elem in iiwa:
        if elem.tag == "link" and elem.get("name") == "base":
            continue
        if elem.tag == "joint" and elem.get("name") == "iiwa_base_joint":
            continue
        e = copy.deepcopy(elem)
        e.set("name", prefix + e.get("name"))
        for tag in ("parent", "child"):
            ref = e.find(tag)
            if ref is not None:
                ref.set("link", prefix + ref.get("link"))
        elems.append(e)
    return elems


def gripper(robot, side, flange):
    """A parallel-jaw gripper on `flange`: palm, two fingers opening along +/-y, a TCP frame."""
    p = f"{side}_gripper"
    joint(robot, f"{p}_mount", "fixed", flange, f"{p}_palm", xyz="0 0 0.045")
    box_link(robot, f"{p}_palm", 0.8, (0.06, 0.16, 0.06), "0 0 0.03")
    for finger, sign in (("left", 1), ("right", -1)):
        box_link(robot, f"{p}_{finger}_finger", 0.05, (0.02, 0.012, 0.06), "0 0 0.03")
        joint(
            robot, f"{p}_{finger}_finger_joint", "prismatic", f"{p}_palm",
            f"{p}_{finger}_finger", xyz=f"0 {sign * 0.006} 0.06", axis=f"0 {sign} 0",
            limit=(0.0, 0.05, 40, 0.1),
        )
    ET.SubElement(robot, "link", name=f"{p}_tcp")
    joint(robot, f"{p}_tcp_frame", "fixed", f"{p}_palm", f"{p}_tcp", xyz="0 0 0.11")


def optical_rpy(tilt):
    """URDF rpy of an optical frame looking along +x of its parent, pitched down by `tilt`."""
    fwd = (math.cos(tilt), 0.0, -math.sin(tilt))
    right = (0.0, -1.0, 0.0)
    down = (-math.sin(tilt), 0.0, -math.cos(tilt))
    # Rotation matrix with columns x = right, y = down, z = forward; R = Rz(yaw) Ry(pitch) Rx(roll).
    r = [[right[i], down[i], fwd[i]] for i in range(3)]
    pitch = math.asin(-r[2][0])
    roll = math.atan2(r[2][1], r[2][2])
    yaw = math.atan2(r[1][0], r[0][0])
    return roll, pitch, yaw


def dual_arm(iiwa):
    robot = ET.Element("robot", name="dual_arm")
    ET.SubElement(robot, "link", name="base")
    box_link(robot, "pedestal", 40.0, (0.4, 0.4, 0.8), "0 0 0.4")
    joint(robot, "pedestal_fixed", "fixed", "base", "pedestal", xyz="0 0 0")
    box_link(robot, "torso", 20.0, (0.3, 0.44, 0.5), "0 0 0.25")
    joint(
        robot, "torso_yaw", "revolute", "pedestal", "torso", xyz="0 0 0.8", axis="0 0 1",
        limit=(-2.0, 2.0, 200, 1.0),
    )
    # Camera in optical convention (z forward, x right, y down) above the torso, looking forward
    # and 40 degrees down.
    tilt = math.radians(40)
    ET.SubElement(robot, "link", name="head_camera")
    joint(
        robot, "head_camera_mount", "fixed", "torso", "head_camera", xyz="0.1 0 0.65",
        rpy=" ".join(repr(round(a, 9)) for a in optical_rpy(tilt)),
    )
    # Each arm's base z axis (joint 1) points sideways out of the torso: +y for the left arm,
    # -y for the right arm, 0.4 m above the torso joint. At q = 0 the arms stick out level.
    for side, roll in (("left", -math.pi / 2), ("right", math.pi / 2)):
        joint(
            robot, f"{side}_arm_mount", "fixed", "torso", f"{side}_iiwa_link_0",
            xyz=f"0 {0.22 if side == 'left' else -0.22} 0.4", rpy=f"{roll!r} 0 0",
        )
        robot.extend(prefixed_arm(iiwa, f"{side}_"))
        gripper(robot, side, f"{side}_iiwa_link_7")
    return robot


def main():
    src = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT.parent / "shared/data/robots"
    note = "Generated by robots/build_urdfs.py from {} (see README.md beside this file)."
    sawyer = load(src, "sawyer/sawyer.urdf")
    # The gripper tip frame of the CAIRO lab's later CC-LfD recordings: 135 mm along right_hand's
    # z axis (the approach axis), same orientation. A massless frame, like the Drake frames above.
    ET.SubElement(sawyer, "link", name="right_gripper_tip")
    joint(sawyer, "right_gripper_tip", "fixed", "right_hand", "right_gripper_tip", xyz="0 0 0.135")
    write(sawyer, OUT / "sawyer/sawyer.urdf", note.format("sawyer/sawyer.urdf"))
    iiwa = load(src, "iiwa14/iiwa14_primitive_collision.urdf")
    write(iiwa, OUT / "iiwa14/iiwa14.urdf", note.format("iiwa14/iiwa14_primitive_collision.urdf"))
    write(
        dual_arm(iiwa), OUT / "dual_arm/dual_arm.urdf",
        note.format("iiwa14/iiwa14_primitive_collision.urdf plus this project's torso and grippers"),
    )
    atlas = load(src, "atlas/atlas_minimal_contact.urdf")
    write(atlas, OUT / "atlas/atlas.urdf", note.format("atlas/atlas_minimal_contact.urdf"))


if __name__ == "__main__":
    main()
