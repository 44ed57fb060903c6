#!/usr/bin/env python3
"""Writes the built-in hands (hands/<name>/hand.urdf and hand.toml).

Kinematics: every number below is a published kinematic fact of the hand
(joint origins and axes in the hand's root frame at the zero pose, limits),
as gathered in the project's hand-facts notes. No vendor file is copied or
read here.

Geometry is dexwm's own primitives (boxes, capsules, cylinders, spheres). For
the six robot hands the link shapes come from measured.py: a few primitives
per link whose surface was fitted to that link's surface on the vendor's
visual meshes at the zero pose (measure.py, which needs ../shared/hands);
links it does not list keep the envelope primitives written below, which are
also where measure.py starts from. The human hand is all envelopes.

Construction: every link frame keeps the root frame's orientation at the zero
pose and sits at its joint's position, so a joint's <origin> is the offset
from its parent joint and its <axis> is the root-frame axis. By the
product-of-exponentials form of forward kinematics, a tree with the same
joint points and axes at the zero pose moves every attached point exactly as
the original does, for every q.

Run: python3 crates/dexwm-kin/hands/generate.py [--check]   (pure Python, no packages;
--check only compares with the committed files)
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

from measured import MEASURED

HERE = Path(__file__).resolve().parent

Vec = tuple[float, float, float]


def sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def scale(a: Vec, s: float) -> Vec:
    return (a[0] * s, a[1] * s, a[2] * s)


def dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def norm(a: Vec) -> float:
    return math.sqrt(dot(a, a))


def unit(a: Vec) -> Vec:
    n = norm(a)
    return scale(a, 1.0 / n)


def rpy_from_matrix(r: list[list[float]]) -> Vec:
    """URDF rpy (fixed axes X, Y, Z) of a rotation matrix."""
    pitch = math.asin(max(-1.0, min(1.0, -r[2][0])))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(r[2][1], r[2][2])
        yaw = math.atan2(r[1][0], r[0][0])
    else:
        roll = math.atan2(-r[1][2], r[1][1])
        yaw = 0.0
    return (roll, pitch, yaw)


def frame_along(d: Vec, hint: Vec = (1.0, 0.0, 0.0)) -> list[list[float]]:
    """Rotation whose z column is d and whose x column is as close to `hint` as possible."""
    z = unit(d)
    if abs(dot(z, unit(hint))) > 0.95:
        hint = (0.0, 1.0, 0.0) if abs(z[1]) < 0.9 else (0.0, 0.0, 1.0)
    x = unit(sub(hint, scale(z, dot(hint, z))))
    y = cross(z, x)
    return [[x[i], y[i], z[i]] for i in range(3)]


def fmt(v: Vec | list[float]) -> str:
    return " ".join(f"{c:.6g}" if abs(c) > 1e-12 else "0" for c in v)


@dataclass
class Shape:
    kind: str  # box | capsule | sphere | cylinder
    centre: Vec  # in the root frame at the zero pose
    size: tuple[float, ...]  # box: (sx, sy, sz); capsule/cylinder: (radius, length); sphere: (radius,)
    axis: Vec = (0.0, 0.0, 1.0)  # long axis (box z, capsule/cylinder axis)
    hint: Vec = (1.0, 0.0, 0.0)  # box x direction


def urdf_pieces(s: Shape) -> list[Shape]:
    """A shape as standard URDF geometry: a capsule is a cylinder with a sphere at each end
    (<capsule> is an extension that urdfdom, pinocchio and ROS tools reject)."""
    if s.kind != "capsule":
        return [s]
    radius, length = s.size
    half = scale(unit(s.axis), length / 2)
    return [
        Shape("cylinder", s.centre, s.size, axis=s.axis),
        Shape("sphere", sub(s.centre, half), (radius,)),
        Shape("sphere", add(s.centre, half), (radius,)),
    ]


@dataclass
class J:
    name: str
    link: str
    parent: str
    pos: Vec
    axis: Vec | None = None  # None: fixed
    lower: float = 0.0
    upper: float = 0.0
    mimic: tuple[str, float, float] | None = None
    continuous: bool = False


@dataclass
class HandDef:
    name: str
    robot: str
    description: str
    root: str
    distal: Vec
    palmar: Vec
    joints: list[J] = field(default_factory=list)
    shapes: dict[str, list[Shape]] = field(default_factory=dict)
    fingers: list[tuple[str, list[str], str]] = field(default_factory=list)
    palm: str = ""
    rest: dict[str, float] = field(default_factory=dict)
    actuated: list[str] | None = None
    density: dict[str, float] = field(default_factory=dict)
    mount_z: float = 0.2

    def joint(self, j: J) -> None:
        self.joints.append(j)

    def shape(self, link: str, s: Shape) -> None:
        self.shapes.setdefault(link, []).append(s)

    def pos_of(self, link: str) -> Vec:
        if link == self.root:
            return (0.0, 0.0, 0.0)
        return next(j.pos for j in self.joints if j.link == link)

    def segment(
        self,
        link: str,
        a: Vec,
        b: Vec,
        radius: float,
        kind: str = "capsule",
        width: tuple[float, float] | None = None,
        hint: Vec = (1.0, 0.0, 0.0),
    ) -> None:
        """A capsule of `radius` (or a box of cross-section `width`) from a to b on `link`."""
        d = sub(b, a)
        length = norm(d)
        centre = scale(add(a, b), 0.5)
        if length < 1e-6:
            self.shape(link, Shape("sphere", centre, (radius,)))
        elif kind == "box":
            assert width is not None
            self.shape(link, Shape("box", centre, (width[0], width[1], length), axis=d, hint=hint))
        else:
            self.shape(link, Shape("capsule", centre, (radius, length), axis=d))

    def chain(
        self,
        links: list[str],
        tip: Vec,
        radii: list[float],
        kind: str = "capsule",
        widths: list[tuple[float, float]] | None = None,
        hint: Vec = (1.0, 0.0, 0.0),
    ) -> None:
        """Segments joint-to-joint along a finger, the last one to the tip point."""
        points = [self.pos_of(l) for l in links] + [tip]
        for i, link in enumerate(links):
            w = widths[i] if widths else None
            self.segment(link, points[i], points[i + 1], radii[i], kind, w, hint)

    def urdf(self) -> str:
        out = [
            '<?xml version="1.0"?>',
            f"<!-- dexwm built-in hand {self.name!r}: {self.description} -->",
            "<!-- Generated by hands/generate.py from published kinematic facts; geometry is dexwm's own. -->",
            f'<robot name="{self.robot}">',
        ]
        links = [self.root] + [j.link for j in self.joints]
        for link in links:
            out.append(f'  <link name="{link}">')
            origin = self.pos_of(link)
            for s in (p for shape in self.shapes.get(link, []) for p in urdf_pieces(shape)):
                centre = sub(s.centre, origin)
                rpy: Vec = (0.0, 0.0, 0.0)
                if s.kind in ("box", "cylinder"):
                    rpy = rpy_from_matrix(frame_along(s.axis, s.hint))
                if s.kind == "box":
                    geom = f'<box size="{fmt(list(s.size))}"/>'
                elif s.kind == "sphere":
                    geom = f'<sphere radius="{s.size[0]:.6g}"/>'
                else:
                    geom = f'<{s.kind} radius="{s.size[0]:.6g}" length="{s.size[1]:.6g}"/>'
                out.append(
                    f'    <collision><origin xyz="{fmt(centre)}" rpy="{fmt(rpy)}"/><geometry>{geom}</geometry></collision>'
                )
            out.append("  </link>")
        for j in self.joints:
            kind = "fixed" if j.axis is None else ("continuous" if j.continuous else "revolute")
            out.append(f'  <joint name="{j.name}" type="{kind}">')
            out.append(f'    <parent link="{j.parent}"/><child link="{j.link}"/>')
            out.append(f'    <origin xyz="{fmt(sub(j.pos, self.pos_of(j.parent)))}" rpy="0 0 0"/>')
            if j.axis is not None:
                out.append(f'    <axis xyz="{fmt(unit(j.axis))}"/>')
                if not j.continuous:
                    out.append(f'    <limit lower="{j.lower:.6g}" upper="{j.upper:.6g}" effort="1" velocity="3"/>')
            if j.mimic:
                out.append(f'    <mimic joint="{j.mimic[0]}" multiplier="{j.mimic[1]:.9g}" offset="{j.mimic[2]:.9g}"/>')
            out.append("  </joint>")
        out.append("</robot>")
        return "\n".join(out) + "\n"

    def mount_rpy(self) -> Vec:
        """Orientation that turns the hand palm-down with the fingers along world +x."""
        d = unit(self.distal)
        p = unit(sub(self.palmar, scale(d, dot(self.palmar, d))))
        src = [d, cross(d, p), p]  # columns
        dst = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)]  # cross(x, -z) = +y
        r = [[sum(dst[k][i] * src[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
        return rpy_from_matrix(r)

    def toml(self) -> str:
        lines = [f'name = "{self.name}"', f'description = "{self.description}"']
        actuated = self.actuated or [j.name for j in self.joints if j.axis is not None and j.mimic is None]
        lines.append("actuated = [" + ", ".join(f'"{a}"' for a in actuated) + "]")
        if self.rest:
            lines.append("rest = { " + ", ".join(f'"{k}" = {v}' for k, v in self.rest.items()) + " }")
        lines.append(f'palm = "{self.palm}"')
        lines.append("")
        lines.append("[mount]")
        lines.append(f"xyz = [0.0, 0.0, {self.mount_z}]")
        lines.append("rpy = [" + ", ".join(f"{v:.6f}" for v in self.mount_rpy()) + "]")
        lines.append('actuated = ["x", "y", "z", "yaw"]')
        for name, joints, tip in self.fingers:
            lines += [
                "",
                "[[fingers]]",
                f'name = "{name}"',
                "joints = [" + ", ".join(f'"{j}"' for j in joints) + "]",
                f'tip = "{tip}"',
            ]
        lines += ["", "[particles]", "reshaping = 200", "pushing = 50", "surface_samples = 20000", "seed = 0"]
        if self.density:
            lines.append("density = { " + ", ".join(f'"{k}" = {v}' for k, v in self.density.items()) + " }")
        return "\n".join(lines) + "\n"


def deg(d: float) -> float:
    return math.radians(d)


# ---------------------------------------------------------------- Ability
def ability() -> HandDef:
    # Manufacturer frame: root at the wrist flange, distal +z, lateral (little->index) -x, palmar +y.
    h = HandDef(
        "ability",
        "dexwm_ability",
        "PSYONIC Ability Hand, 6 DoF, four-bar fingers as q2 = 1.05851325 q1",
        "base",
        distal=(0, 0, 1),
        palmar=(0, 1, 0),
        palm="base",
    )
    m = 1.05851325
    fingers = {
        "index": (
            (-0.0280, -0.0090, 0.0960),
            (-0.0297, -0.0153, 0.1341),
            (-0.0299, -0.0088, 0.1667),
            (-0.992, 0.121, -0.025),
        ),
        "middle": (
            (-0.0080, -0.0120, 0.0990),
            (-0.0077, -0.0183, 0.1371),
            (-0.0071, -0.0118, 0.1697),
            (-0.999, 0.043, 0.014),
        ),
        "ring": (
            (0.0120, -0.0100, 0.0970),
            (0.0142, -0.0163, 0.1350),
            (0.0156, -0.0098, 0.1676),
            (-0.998, -0.038, 0.053),
        ),
        "pinky": (
            (0.0310, -0.0070, 0.0910),
            (0.0332, -0.0133, 0.1290),
            (0.0337, -0.0068, 0.1616),
            (-0.994, -0.102, 0.041),
        ),
    }
    for f, (p1, p2, tip, axis) in fingers.items():
        h.joint(J(f"{f}_q1", f"{f}_proximal", "base", p1, axis, 0.0, 1.74))
        h.joint(J(f"{f}_q2", f"{f}_distal", f"{f}_proximal", p2, axis, 0.0, 1.844, mimic=(f"{f}_q1", m, 0.0)))
        h.joint(J(f"{f}_tip_joint", f"{f}_tip", f"{f}_distal", tip))
        h.segment(f"{f}_proximal", p1, p2, 0.009)
        # The distal segment is pre-bent; it runs past the pad frame toward the nail.
        h.segment(f"{f}_distal", p2, add(tip, scale(unit(sub(tip, p2)), 0.006)), 0.009)
    t1, t2, tt = (-0.0240, 0.0038, 0.0323), (-0.0500, -0.0015, 0.0494), (-0.1012, 0.0024, 0.0793)
    h.joint(J("thumb_q1", "thumb_proximal", "base", t1, (0.088, 0.0, 0.996), -1.74, 0.0))
    h.joint(J("thumb_q2", "thumb_distal", "thumb_proximal", t2, (-0.205, 0.949, -0.242), 0.0, 1.74))
    h.joint(J("thumb_tip_joint", "thumb_tip", "thumb_distal", tt))
    h.segment("thumb_proximal", t1, t2, 0.011)
    h.segment("thumb_distal", t2, tt, 0.012)
    # Palm shell x -0.040..0.041, y -0.030..0.023, z 0.014..0.092; wrist disc 0.040 diameter at the bottom.
    h.shape("base", Shape("box", (0.0005, -0.0035, 0.053), (0.078, 0.050, 0.078)))
    h.shape("base", Shape("cylinder", (0.0, 0.0, 0.007), (0.020, 0.014)))
    h.fingers = [
        ("thumb", ["thumb_q1", "thumb_q2"], "thumb_tip"),
        ("index", ["index_q1"], "index_tip"),
        ("middle", ["middle_q1"], "middle_tip"),
        ("ring", ["ring_q1"], "ring_tip"),
        ("little", ["pinky_q1"], "pinky_tip"),
    ]
    h.actuated = ["index_q1", "middle_q1", "ring_q1", "pinky_q1", "thumb_q1", "thumb_q2"]
    return h


# ---------------------------------------------------------------- Allegro
def allegro() -> HandDef:
    # Root at the top of the palm: distal +z, lateral (ring->index) +y, palmar +x.
    h = HandDef(
        "allegro",
        "dexwm_allegro",
        "Wonik Allegro Hand v4, 16 DoF",
        "palm",
        distal=(0, 0, 1),
        palmar=(1, 0, 0),
        palm="palm",
    )
    lim = [(-0.470, 0.470), (-0.196, 1.610), (-0.174, 1.709), (-0.227, 1.618)]
    fingers = {
        "index": (
            0,
            [(0.0, 0.0435, -0.0015), (0.0, 0.0449, 0.0148), (0.0, 0.0496, 0.0686), (0.0, 0.0530, 0.1068)],
            (0.0, 0.0564, 0.1454),
            [(0.0, 0.087, 0.996), (0.0, 0.996, -0.087), (0.0, 0.996, -0.087), (0.0, 0.996, -0.087)],
        ),
        "middle": (
            4,
            [(0.0, 0.0, 0.0007), (0.0, 0.0, 0.0171), (0.0, 0.0, 0.0711), (0.0, 0.0, 0.1095)],
            (0.0, 0.0, 0.1482),
            [(0, 0, 1), (0, 1, 0), (0, 1, 0), (0, 1, 0)],
        ),
        "ring": (
            8,
            [(0.0, -0.0435, -0.0015), (0.0, -0.0449, 0.0148), (0.0, -0.0496, 0.0686), (0.0, -0.0530, 0.1068)],
            (0.0, -0.0564, 0.1454),
            [(0.0, -0.087, 0.996), (0.0, 0.996, 0.087), (0.0, 0.996, 0.087), (0.0, 0.996, 0.087)],
        ),
    }
    names = ["base", "proximal", "medial", "distal"]
    groups = []
    for f, (j0, pos, tip, axes) in fingers.items():
        parent = "palm"
        for k in range(4):
            link = f"{f}_{names[k]}"
            h.joint(J(f"joint_{j0 + k}.0", link, parent, pos[k], axes[k], *lim[k]))
            parent = link
        h.joint(J(f"joint_{j0 + 3}.0_tip", f"{f}_tip", parent, tip))
        links = [f"{f}_{n}" for n in names]
        pts = pos + [tip]
        # Phalanges: 0.0196 (palmar-dorsal) x 0.0275 boxes; the tip a 0.012 sphere ending at the tip frame.
        h.segment(links[0], pts[0], pts[1], 0.0, "box", (0.0196, 0.0275))
        h.segment(links[1], pts[1], pts[2], 0.0, "box", (0.0196, 0.0275))
        h.segment(links[2], pts[2], pts[3], 0.0, "box", (0.0196, 0.0275))
        d = unit(sub(pts[4], pts[3]))
        end = sub(pts[4], scale(d, 0.012))
        h.segment(links[3], pts[3], end, 0.0, "box", (0.0196, 0.0275))
        h.shape(links[3], Shape("sphere", end, (0.012,)))
        groups.append((f, [f"joint_{j0 + k}.0" for k in range(4)], f"{f}_tip"))
    tpos = [
        (-0.0182, 0.0193, -0.0460),
        (-0.0132, 0.0567, -0.0764),
        (-0.0132, 0.0744, -0.0779),
        (-0.0132, 0.1256, -0.0824),
    ]
    ttip = (-0.0132, 0.1797, -0.0871)
    taxes = [(0.0, -0.087, -0.996), (0.0, 0.996, -0.087), (1, 0, 0), (1, 0, 0)]
    tlim = [(0.263, 1.396), (-0.105, 1.163), (-0.189, 1.644), (-0.162, 1.719)]
    parent = "palm"
    for k in range(4):
        link = f"thumb_{names[k]}"
        h.joint(J(f"joint_{12 + k}.0", link, parent, tpos[k], taxes[k], *tlim[k]))
        parent = link
    h.joint(J("joint_15.0_tip", "thumb_tip", parent, ttip))
    # Thumb base housing 0.036 x 0.034 x 0.046 around the first two joints.
    h.shape(
        "thumb_base", Shape("box", scale(add(tpos[0], tpos[1]), 0.5), (0.036, 0.034, 0.046), axis=sub(tpos[1], tpos[0]))
    )
    h.segment("thumb_proximal", tpos[1], tpos[2], 0.0, "box", (0.0196, 0.0275), hint=(1, 0, 0))
    h.segment("thumb_medial", tpos[2], tpos[3], 0.0, "box", (0.0196, 0.0275), hint=(1, 0, 0))
    d = unit(sub(ttip, tpos[3]))
    end = sub(ttip, scale(d, 0.012))
    h.segment("thumb_distal", tpos[3], end, 0.0, "box", (0.0196, 0.0275), hint=(1, 0, 0))
    h.shape("thumb_distal", Shape("sphere", end, (0.012,)))
    groups.insert(0, ("thumb", [f"joint_{12 + k}.0" for k in range(4)], "thumb_tip"))
    # Palm block x -0.030..0.012, y -0.056..0.056, z -0.095..0.002.
    h.shape("palm", Shape("box", (-0.009, 0.0, -0.0465), (0.042, 0.112, 0.097)))
    h.fingers = groups
    h.rest = {"joint_12.0": 0.263}
    h.actuated = [f"joint_{i}.0" for i in range(16)]
    return h


# ---------------------------------------------------------------- XHand
def xhand() -> HandDef:
    # Root at the wrist flange: distal -z, lateral (little->index) +x, palmar +y.
    h = HandDef(
        "xhand", "dexwm_xhand", "Robotera XHAND1, 12 DoF", "palm", distal=(0, 0, -1), palmar=(0, 1, 0), palm="palm"
    )
    fl = (0.0, 1.920)
    x_axis = (1.0, 0.0, 0.0)
    h.joint(
        J("right_hand_index_bend_joint", "index_abduction", "palm", (0.0265, 0.0065, -0.0899), (0, 1, 0), -0.175, 0.175)
    )
    h.joint(J("right_hand_index_joint1", "index_proximal", "index_abduction", (0.0265, 0.0065, -0.1077), x_axis, *fl))
    h.joint(J("right_hand_index_joint2", "index_distal", "index_proximal", (0.0265, 0.0065, -0.1635), x_axis, *fl))
    h.joint(J("right_hand_index_tip", "index_tip", "index_distal", (0.0265, 0.0065, -0.2060)))
    for f, x, tipz in [("mid", 0.0040, -0.2061), ("ring", -0.0160, -0.2035), ("pinky", -0.0360, -0.2005)]:
        z1 = {"mid": -0.1082, "ring": -0.1052, "pinky": -0.1022}[f]
        h.joint(J(f"right_hand_{f}_joint1", f"{f}_proximal", "palm", (x, 0.0065, z1), x_axis, *fl))
        h.joint(J(f"right_hand_{f}_joint2", f"{f}_distal", f"{f}_proximal", (x, 0.0065, z1 - 0.0558), x_axis, *fl))
        h.joint(J(f"right_hand_{f}_tip", f"{f}_tip", f"{f}_distal", (x, 0.0065, tipz)))
        h.segment(f"{f}_proximal", (x, 0.0065, z1), (x, 0.0065, z1 - 0.0558), 0.0, "box", (0.016, 0.024))
        h.segment(f"{f}_distal", (x, 0.0065, z1 - 0.0558), (x, 0.0065, tipz - 0.004), 0.0, "box", (0.017, 0.022))
    h.segment("index_abduction", (0.0265, 0.0065, -0.084), (0.0265, 0.0065, -0.1077), 0.0, "box", (0.016, 0.026))
    h.segment("index_proximal", (0.0265, 0.0065, -0.1077), (0.0265, 0.0065, -0.1635), 0.0, "box", (0.016, 0.024))
    h.segment("index_distal", (0.0265, 0.0065, -0.1635), (0.0265, 0.0065, -0.2100), 0.0, "box", (0.017, 0.022))
    ta = (-0.039, 0.965, 0.259)
    t0, t1, t2, tt = (
        (0.0228, 0.0095, -0.0305),
        (0.0514, 0.0178, -0.0287),
        (0.1067, 0.0201, -0.0287),
        (0.1570, 0.0221, -0.0287),
    )
    h.joint(J("right_hand_thumb_bend_joint", "thumb_base", "palm", t0, (0, 0, 1), 0.0, 1.830))
    h.joint(J("right_hand_thumb_rota_joint1", "thumb_proximal", "thumb_base", t1, ta, -1.050, 1.570))
    h.joint(J("right_hand_thumb_rota_joint2", "thumb_distal", "thumb_proximal", t2, ta, -0.175, 1.830))
    h.joint(J("right_hand_thumb_tip", "thumb_tip", "thumb_distal", tt))
    h.segment("thumb_base", t0, t1, 0.012)
    h.segment("thumb_proximal", t1, t2, 0.0, "box", (0.034, 0.028), hint=(0, 1, 0))
    h.segment("thumb_distal", t2, add(tt, (0.006, 0.0, 0.0)), 0.0, "box", (0.032, 0.024), hint=(0, 1, 0))
    # Palm x -0.050..0.044, y -0.025..0.025, z 0..-0.118 (finger bases sit at its lower edge).
    h.shape("palm", Shape("box", (-0.003, 0.0, -0.050), (0.092, 0.046, 0.100)))
    h.fingers = [
        (
            "thumb",
            ["right_hand_thumb_bend_joint", "right_hand_thumb_rota_joint1", "right_hand_thumb_rota_joint2"],
            "thumb_tip",
        ),
        ("index", ["right_hand_index_bend_joint", "right_hand_index_joint1", "right_hand_index_joint2"], "index_tip"),
        ("middle", ["right_hand_mid_joint1", "right_hand_mid_joint2"], "mid_tip"),
        ("ring", ["right_hand_ring_joint1", "right_hand_ring_joint2"], "ring_tip"),
        ("little", ["right_hand_pinky_joint1", "right_hand_pinky_joint2"], "pinky_tip"),
    ]
    return h


# ---------------------------------------------------------------- LEAP
def leap() -> HandDef:
    # Root `base`: distal +z, lateral (ring->index) +y, palmar +x. Joint names are the Dynamixel IDs.
    h = HandDef(
        "leap",
        "dexwm_leap",
        "LEAP Hand, 16 DoF, joint names are Dynamixel IDs",
        "palm",
        distal=(0, 0, 1),
        palmar=(1, 0, 0),
        palm="palm",
    )
    fingers = {
        "index": (
            0,
            (0.0187, 0.0610, 0.0910),
            (0.0065, 0.0465, 0.1291),
            (0.0195, 0.0608, 0.1441),
            (0.0195, 0.0606, 0.1802),
            (0.0195, 0.0456, 0.2282),
        ),
        "middle": (
            4,
            (0.0187, 0.0156, 0.0909),
            (0.0065, 0.0011, 0.1290),
            (0.0195, 0.0154, 0.1440),
            (0.0195, 0.0152, 0.1801),
            (0.0195, 0.0002, 0.2281),
        ),
        "ring": (
            8,
            (0.0187, -0.0298, 0.0909),
            (0.0065, -0.0443, 0.1290),
            (0.0195, -0.0300, 0.1440),
            (0.0195, -0.0302, 0.1801),
            (0.0195, -0.0452, 0.2281),
        ),
    }
    groups = []
    for f, (j0, mcp, abd, pip, dip, tip) in fingers.items():
        # The MCP flexion joint (id j0+1) comes first, then abduction (j0), PIP (j0+2), DIP (j0+3).
        h.joint(J(str(j0 + 1), f"{f}_mcp", "palm", mcp, (0, 1, 0), -0.314, 2.230))
        h.joint(J(str(j0), f"{f}_proximal", f"{f}_mcp", abd, (1, 0, 0), -1.047, 1.047))
        h.joint(J(str(j0 + 2), f"{f}_medial", f"{f}_proximal", pip, (0, 1, 0), -0.506, 1.885))
        h.joint(J(str(j0 + 3), f"{f}_distal", f"{f}_medial", dip, (0, 1, 0), -0.366, 2.042))
        h.joint(J(f"{f}_tip_joint", f"{f}_tip", f"{f}_distal", tip))
        yc = tip[1]  # the servo column's centre line runs through the fingertip
        # Servo bodies as boxes on the column (~0.030 thick, ~0.032 wide); the abduction
        # servo stands out on the dorsal side (x < 0) between the MCP and PIP joints.
        h.segment(f"{f}_mcp", (0.0195, yc, 0.088), (0.0195, yc, 0.124), 0.0, "box", (0.032, 0.034))
        h.segment(f"{f}_proximal", (-0.006, yc, 0.106), (-0.006, yc, 0.152), 0.0, "box", (0.032, 0.032))
        h.segment(f"{f}_medial", (0.0195, yc, 0.124), (0.0195, yc, 0.180), 0.0, "box", (0.030, 0.030))
        h.segment(f"{f}_distal", (0.0200, yc, 0.180), (0.0200, yc, 0.2282), 0.0, "box", (0.026, 0.026))
        groups.append((f, [str(j0 + 1), str(j0), str(j0 + 2), str(j0 + 3)], f"{f}_tip"))
    t = [(0.0216, 0.0368, 0.0287), (0.0216, 0.0511, 0.0157), (0.0071, 0.0681, 0.0157), (0.0069, 0.1147, 0.0157)]
    tt = (0.0219, 0.1747, 0.0157)
    h.joint(J("12", "thumb_base", "palm", t[0], (0, 0, -1), -0.349, 2.094))
    h.joint(J("13", "thumb_proximal", "thumb_base", t[1], (0, 1, 0), -0.470, 2.443))
    h.joint(J("14", "thumb_medial", "thumb_proximal", t[2], (1, 0, 0), -1.200, 1.900))
    h.joint(J("15", "thumb_distal", "thumb_medial", t[3], (1, 0, 0), -1.340, 1.880))
    h.joint(J("thumb_tip_joint", "thumb_tip", "thumb_distal", tt))
    h.segment("thumb_base", t[0], t[1], 0.012)
    h.segment(
        "thumb_proximal", (0.0145, 0.0511, 0.0157), (0.0145, 0.0681, 0.0157), 0.0, "box", (0.030, 0.030), hint=(1, 0, 0)
    )
    h.segment(
        "thumb_medial", (0.0145, 0.0681, 0.0157), (0.0145, 0.1147, 0.0157), 0.0, "box", (0.030, 0.030), hint=(1, 0, 0)
    )
    h.segment(
        "thumb_distal", (0.0145, 0.1147, 0.0157), (0.0145, 0.1747, 0.0157), 0.0, "box", (0.026, 0.026), hint=(1, 0, 0)
    )
    # Palm x -0.011..0.035, y -0.061..0.064, z -0.002..0.101 (the MCP servos stand on its top edge).
    h.shape("palm", Shape("box", (0.012, 0.0015, 0.045), (0.046, 0.124, 0.094)))
    h.fingers = [("thumb", ["12", "13", "14", "15"], "thumb_tip")] + groups
    h.actuated = [str(i) for i in range(16)]
    return h


# ---------------------------------------------------------------- Shadow
SHADOW_FINGERS = {
    # prefix: (knuckle x, knuckle z, sign of the J4 axis along palm y) in the palm frame
    "ff": (0.033, 0.095, -1.0),
    "mf": (0.011, 0.099, -1.0),
    "rf": (-0.011, 0.095, 1.0),
}


def shadow_hand(h: HandDef, palm_pose, palm: str) -> None:
    """Adds the 22-joint Shadow hand to link `palm`, whose frame is at `palm_pose` (R, t) in the root frame."""
    r, t = palm_pose

    def P(p: Vec) -> Vec:
        return add(t, tuple(sum(r[i][k] * p[k] for k in range(3)) for i in range(3)))  # type: ignore[return-value]

    def A(a: Vec) -> Vec:
        return tuple(sum(r[i][k] * a[k] for k in range(3)) for i in range(3))  # type: ignore[return-value]

    flex = (-0.262, 1.571)
    groups = []
    for f, (x, z, abd_sign) in SHADOW_FINGERS.items():
        F = f.upper()
        knuckle = (x, 0.0, z)
        j2, j1, tip = (x, 0.0, z + 0.045), (x, 0.0, z + 0.070), (x, 0.0, z + 0.096)
        h.joint(J(f"{F}J4", f"{f}knuckle", palm, P(knuckle), A((0, abd_sign, 0)), -0.349, 0.349))
        h.joint(J(f"{F}J3", f"{f}proximal", f"{f}knuckle", P(knuckle), A((1, 0, 0)), *flex))
        h.joint(J(f"{F}J2", f"{f}middle", f"{f}proximal", P(j2), A((1, 0, 0)), 0.0, 1.571))
        h.joint(J(f"{F}J1", f"{f}distal", f"{f}middle", P(j1), A((1, 0, 0)), 0.0, 1.571))
        h.joint(J(f"{F}tip", f"{f}tip", f"{f}distal", P(tip)))
        h.shape(f"{f}knuckle", Shape("sphere", P(knuckle), (0.009,)))
        h.segment(f"{f}proximal", P(knuckle), P(j2), 0.0095)
        h.segment(f"{f}middle", P(j2), P(j1), 0.009)
        h.segment(f"{f}distal", P(j1), P((x, -0.001, z + 0.088)), 0.008)
        groups.append(
            ({"ff": "index", "mf": "middle", "rf": "ring"}[f], [f"{F}J4", f"{F}J3", f"{F}J2", f"{F}J1"], f"{f}tip")
        )
    # Little finger: a metacarpal joint LFJ5 then the same four joints.
    lf5, lk = (-0.033, 0.0, 0.0207), (-0.033, 0.0, 0.0866)
    h.joint(J("LFJ5", "lfmetacarpal", palm, P(lf5), A((0.574, 0.0, 0.819)), 0.0, 0.785))
    h.joint(J("LFJ4", "lfknuckle", "lfmetacarpal", P(lk), A((0, 1, 0)), -0.349, 0.349))
    h.joint(J("LFJ3", "lfproximal", "lfknuckle", P(lk), A((1, 0, 0)), *flex))
    h.joint(J("LFJ2", "lfmiddle", "lfproximal", P((-0.033, 0.0, 0.1316)), A((1, 0, 0)), 0.0, 1.571))
    h.joint(J("LFJ1", "lfdistal", "lfmiddle", P((-0.033, 0.0, 0.1566)), A((1, 0, 0)), 0.0, 1.571))
    h.joint(J("LFtip", "lftip", "lfdistal", P((-0.033, 0.0, 0.1826))))
    h.shape(
        "lfmetacarpal",
        Shape("box", P((-0.030, -0.004, 0.055)), (0.024, 0.024, 0.050), axis=A((0, 0, 1)), hint=A((1, 0, 0))),
    )
    h.shape("lfknuckle", Shape("sphere", P(lk), (0.009,)))
    h.segment("lfproximal", P(lk), P((-0.033, 0.0, 0.1316)), 0.0095)
    h.segment("lfmiddle", P((-0.033, 0.0, 0.1316)), P((-0.033, 0.0, 0.1566)), 0.009)
    h.segment("lfdistal", P((-0.033, 0.0, 0.1566)), P((-0.033, -0.001, 0.1746)), 0.008)
    groups.append(("little", ["LFJ5", "LFJ4", "LFJ3", "LFJ2", "LFJ1"], "lftip"))
    # Thumb: J5 and J4 at one point, J3 and J2 at the next, then J1.
    b, m, d, tip = (
        (0.0340, -0.0086, 0.0290),
        (0.0609, -0.0086, 0.0559),
        (0.0835, -0.0086, 0.0785),
        (0.1029, -0.0086, 0.0979),
    )
    h.joint(J("THJ5", "thbase", palm, P(b), A((-0.707, 0.0, -0.707)), -1.047, 1.047))
    h.joint(J("THJ4", "thproximal", "thbase", P(b), A((0.707, 0.0, -0.707)), 0.0, 1.222))
    h.joint(J("THJ3", "thhub", "thproximal", P(m), A((0.707, 0.0, -0.707)), -0.209, 0.209))
    h.joint(J("THJ2", "thmiddle", "thhub", P(m), A((0.0, -1.0, 0.0)), -0.698, 0.698))
    h.joint(J("THJ1", "thdistal", "thmiddle", P(d), A((0.0, -1.0, 0.0)), -0.262, 1.571))
    h.joint(J("THtip", "thtip", "thdistal", P(tip)))
    h.segment("thproximal", P(b), P(m), 0.013)
    h.segment("thmiddle", P(m), P(d), 0.011)
    h.segment("thdistal", P(d), P(add(d, scale(unit(sub(tip, d)), 0.020))), 0.010)
    groups.insert(0, ("thumb", ["THJ5", "THJ4", "THJ3", "THJ2", "THJ1"], "thtip"))
    # Palm: x -0.040..0.042, y -0.022..0.012, z -0.003..0.091.
    h.shape(palm, Shape("box", P((0.001, -0.005, 0.044)), (0.082, 0.034, 0.094), axis=A((0, 0, 1)), hint=A((1, 0, 0))))
    h.fingers = groups


IDENTITY = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def shadow_noforearm() -> HandDef:
    # Palm frame: distal +z, lateral (little->first) +x, palmar -y.
    h = HandDef(
        "shadow-noforearm",
        "dexwm_shadow_noforearm",
        "Shadow Dexterous Hand E3M5 without forearm, 22 joints",
        "palm",
        distal=(0, 0, 1),
        palmar=(0, -1, 0),
        palm="palm",
    )
    shadow_hand(h, (IDENTITY, (0.0, 0.0, 0.0)), "palm")
    return h


def shadow() -> HandDef:
    # Root at the forearm base; the forearm turned +90 deg about z, so palm x = root +y, palm y = root -x.
    h = HandDef(
        "shadow",
        "dexwm_shadow",
        "Shadow Dexterous Hand E3M5 with forearm and wrist, 24 joints",
        "forearm",
        distal=(0, 0, 1),
        palmar=(1, 0, 0),
        palm="palm",
        mount_z=0.45,
    )
    h.joint(J("WRJ2", "wrist", "forearm", (0.0100, 0.0, 0.2130), (-1, 0, 0), -0.524, 0.175))
    h.joint(J("WRJ1", "palm", "wrist", (0.0100, 0.0, 0.2470), (0, 1, 0), -0.698, 0.489))
    rz90 = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    shadow_hand(h, (rz90, (0.0100, 0.0, 0.2470)), "palm")
    # Forearm shell ~0.135 across and 0.228 long; wrist block 0.067 x 0.031 x 0.058 between the joints.
    h.shape("forearm", Shape("cylinder", (0.0, 0.0, 0.0925), (0.0672, 0.185)))
    h.shape("forearm", Shape("cylinder", (0.0, 0.0, 0.200), (0.032, 0.030)))
    h.shape("wrist", Shape("box", (0.010, 0.0, 0.228), (0.031, 0.067, 0.040)))
    return h


# ---------------------------------------------------------------- Human
def human() -> HandDef:
    """An adult right hand (hand length 0.19 m) from anthropometric segment ratios.

    Frame at the wrist crease: distal +z, lateral (little->index) +x, palmar -y.
    MCP 2 DoF (abduction, flexion), PIP and DIP 1 DoF each; thumb CMC 2 DoF, MCP 1, IP 1: 20 DoF.
    """
    hl = 0.19
    h = HandDef(
        "human",
        "dexwm_human",
        "adult human right hand, 20 DoF, from anthropometric ratios (hand length 0.19 m)",
        "palm",
        distal=(0, 0, 1),
        palmar=(0, -1, 0),
        palm="palm",
    )
    # Segment ratios of hand length (metacarpal, proximal, middle, distal).
    ratios = {
        "index": (0.374, 0.265, 0.143, 0.097),
        "middle": (0.373, 0.277, 0.170, 0.108),
        "ring": (0.336, 0.259, 0.165, 0.107),
        "little": (0.295, 0.206, 0.117, 0.093),
    }
    xs = {"index": 0.030, "middle": 0.010, "ring": -0.010, "little": -0.029}
    radius = {"index": 0.0095, "middle": 0.0098, "ring": 0.0092, "little": 0.0082}
    groups = []
    for f, (mc, pp, mp, dp) in ratios.items():
        x, r = xs[f], radius[f]
        mcp = (x, 0.0, mc * hl)
        pip = (x, 0.0, (mc + pp) * hl)
        dip = (x, 0.0, (mc + pp + mp) * hl)
        tip = (x, 0.0, (mc + pp + mp + dp) * hl)
        h.joint(
            J(
                f"{f}_mcp_abduction",
                f"{f}_knuckle",
                "palm",
                mcp,
                (0, -1, 0) if f in ("index", "middle") else (0, 1, 0),
                -0.35,
                0.35,
            )
        )
        h.joint(J(f"{f}_mcp_flexion", f"{f}_proximal", f"{f}_knuckle", mcp, (1, 0, 0), -0.17, 1.57))
        h.joint(J(f"{f}_pip", f"{f}_middle", f"{f}_proximal", pip, (1, 0, 0), 0.0, 1.75))
        h.joint(J(f"{f}_dip", f"{f}_distal", f"{f}_middle", dip, (1, 0, 0), 0.0, 1.40))
        h.joint(J(f"{f}_tip_joint", f"{f}_tip", f"{f}_distal", tip))
        h.segment(f"{f}_proximal", mcp, pip, r)
        h.segment(f"{f}_middle", pip, dip, r * 0.9)
        h.segment(f"{f}_distal", dip, sub(tip, (0.0, 0.0, r * 0.75)), r * 0.75)
        groups.append((f, [f"{f}_mcp_abduction", f"{f}_mcp_flexion", f"{f}_pip", f"{f}_dip"], f"{f}_tip"))
    # Thumb: CMC near the wrist on the index side, the metacarpal pointing 45 deg between +x and +z.
    cmc = (0.022, -0.012, 0.022)
    along = unit((0.707, -0.25, 0.707))
    mcp = add(cmc, scale(along, 0.251 * hl))
    ip = add(mcp, scale(along, 0.196 * hl))
    tip = add(ip, scale(along, 0.158 * hl))
    h.joint(J("thumb_cmc_abduction", "thumb_trapezium", "palm", cmc, (0, 0, 1), -0.30, 0.90))
    h.joint(J("thumb_cmc_flexion", "thumb_metacarpal", "thumb_trapezium", cmc, cross(along, (0, -1, 0)), -0.40, 0.80))
    h.joint(J("thumb_mcp", "thumb_proximal", "thumb_metacarpal", mcp, cross(along, (0, -1, 0)), 0.0, 0.96))
    h.joint(J("thumb_ip", "thumb_distal", "thumb_proximal", ip, cross(along, (0, -1, 0)), -0.17, 1.40))
    h.joint(J("thumb_tip_joint", "thumb_tip", "thumb_distal", tip))
    h.segment("thumb_metacarpal", cmc, mcp, 0.012)
    h.segment("thumb_proximal", mcp, ip, 0.0105)
    h.segment("thumb_distal", ip, sub(tip, scale(along, 0.008)), 0.0095)
    groups.insert(0, ("thumb", ["thumb_cmc_abduction", "thumb_cmc_flexion", "thumb_mcp", "thumb_ip"], "thumb_tip"))
    # Palm: breadth across the metacarpal heads 0.085, about 0.030 thick, wrist crease to the MCP line.
    h.shape("palm", Shape("box", (0.0, -0.002, 0.036), (0.080, 0.028, 0.068)))
    h.fingers = groups
    return h


def apply_measured(h: HandDef) -> None:
    """Replaces the shapes of every link measured on the vendor meshes (measured.py)."""
    for link, shapes in MEASURED.get(h.name, {}).items():
        assert link == h.root or any(j.link == link for j in h.joints), f"{h.name}: no link {link}"
        h.shapes[link] = []
        for s in shapes:
            if s[0] == "capsule":
                h.segment(link, s[1], s[2], s[3])
            elif s[0] == "box":
                h.shape(link, Shape("box", s[1], s[2], axis=s[3], hint=s[4]))
            else:
                assert s[0] == "cylinder", f"{h.name} {link}: unknown shape {s[0]!r}"
                h.shape(link, Shape("cylinder", s[1], (s[2], s[3]), axis=s[4]))


HANDS = (ability, allegro, xhand, leap, shadow, shadow_noforearm, human)


def main() -> None:
    check = "--check" in sys.argv[1:]
    stale = []
    for make in HANDS:
        hand = make()
        apply_measured(hand)
        out = HERE / hand.name
        for path, text in ((out / "hand.urdf", hand.urdf()), (out / "hand.toml", hand.toml())):
            if check:
                if not path.exists() or path.read_text() != text:
                    stale.append(str(path.relative_to(HERE)))
            else:
                out.mkdir(exist_ok=True)
                path.write_text(text)
        if not check:
            print(f"wrote {out.relative_to(HERE)}: {sum(j.axis is not None for j in hand.joints)} moving joints")
    if stale:
        sys.exit("out of date (run generate.py): " + ", ".join(stale))


if __name__ == "__main__":
    main()
