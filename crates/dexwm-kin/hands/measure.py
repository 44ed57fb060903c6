#!/usr/bin/env python3
"""Measures the built-in robot hands' link geometry on the vendor meshes.

For every link of a built-in hand, fits a few primitives (boxes, capsules)
whose surface lies closest to the surface of the same link on the vendor's
visual meshes, at the zero pose, and writes them to measured.py, which
generate.py turns into URDF primitives. Links correspond through the joint
that moves them (both files share joint names). The vendor files stay in
../shared/hands: only the fitted primitives' numbers enter the project.

Per link it tries the current shapes and k = 1, 2, 3 boxes started from
k-means clusters of the vendor link's points (palms: k = 3, 4, 5 and the
hand-made PALM_STARTS), refines each with Powell's method on the symmetric
Chamfer distance between the primitives' surface samples and the vendor
link's points, and keeps the best, each extra primitive costing PENALTY; a
link keeps its recorded fit unless the new one is closer.

Steps (maintainers only; needs ../shared/hands, numpy and scipy):
    DEXWM_DUMP_DIR=/tmp/hands cargo test --release -p dexwm-kin --test vendor builtin
    python3 crates/dexwm-kin/hands/measure.py /tmp/hands [--hand leap] [--link palm]
    python3 crates/dexwm-kin/hands/generate.py
"""

from __future__ import annotations

import argparse
import ast
import math
import multiprocessing
import xml.etree.ElementTree as ET
from pathlib import Path

import generate
import numpy as np
from scipy.cluster.vq import kmeans2
from scipy.optimize import minimize
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

HERE = Path(__file__).resolve().parent
SHARED = HERE.parents[2] / "../shared/hands"
VENDOR = {
    "ability": "ability_hand/psyonic_official/ability_hand_right_large_no_fsr.urdf",
    "allegro": "allegro_hand/allegro_hand_right.urdf",
    "xhand": "xhand/xhand_right.urdf",
    "leap": "leap_hand/leap_hand_right.urdf",
    "shadow": "shadow_hand/shadow_hand_right.urdf",
    "shadow-noforearm": "shadow_hand_no_forearm/shadow_hand_right_no_forearm.urdf",
}
# Hand-made starting shapes for the palms (centre, box size or cylinder (radius,
# length), rotation vector), tried
# beside the current shapes and the k-means boxes: the rigid bodies at the root have
# tapers, wrist flanges and knuckle housings that clusters of surface points miss.
PALM_STARTS = {
    "ability": [
        ((0.0005, -0.014, 0.054), (0.078, 0.030, 0.104), (0, 0, 0)),
        ((0.0005, 0.004, 0.045), (0.072, 0.030, 0.092), (0.27, 0, 0)),
        ((0.001, -0.003, 0.007), (0.078, 0.050, 0.014), (0, 0, 0)),
        ((0.0, -0.015, 0.098), (0.07, 0.02, 0.012), (0, 0, 0)),
    ],
    "xhand": [
        ((-0.003, 0.0, -0.06), (0.094, 0.048, 0.08), (0, 0, 0)),
        ((0.0, 0.0, -0.012), (0.07, 0.046, 0.024), (0, 0, 0)),
        ((-0.003, 0.0, -0.106), (0.085, 0.03, 0.014), (0, 0, 0)),
    ],
    "leap": [
        ((0.012, 0.012, 0.039), (0.046, 0.10, 0.078), (0, 0, 0)),
        ((0.012, -0.045, 0.045), (0.046, 0.02, 0.08), (-0.35, 0, 0)),
        ((0.010, 0.046, 0.089), (0.04, 0.034, 0.022), (0, 0, 0)),
        ((0.010, 0.0, 0.089), (0.04, 0.034, 0.022), (0, 0, 0)),
        ((0.010, -0.045, 0.089), (0.04, 0.034, 0.022), (0, 0, 0)),
    ],
    "allegro": [
        ((-0.009, 0.0, -0.0465), (0.041, 0.113, 0.097), (0, 0, 0)),
        ((-0.009, 0.0, -0.085), (0.03, 0.10, 0.02), (0, 0, 0)),
    ],
    "shadow-noforearm": [
        ((0.0, 0.0, 0.045), (0.084, 0.023, 0.094), (0, 0, 0)),
        ((0.0, 0.0, 0.0), (0.06, 0.024, 0.024), (0, 0, 0)),
        ((0.02, -0.015, 0.02), (0.04, 0.012, 0.04), (0, 0, 0)),
    ],
    # Shadow's forearm: (radius, length) cylinders, a shell rounded at the top and a neck.
    "shadow": [
        ((0.0, 0.0, 0.0875), (0.0672, 0.175), (0, 0, 0)),
        ((0.0, 0.0, 0.18), (0.06, 0.012), (0, 0, 0)),
        ((0.0, 0.0, 0.195), (0.035, 0.03), (0, 0, 0)),
    ],
}
DENSITY = 0.4e6  # primitive surface samples per square metre
PENALTY = 0.4e-3  # metres of Chamfer an extra primitive must win
MIN_HALF = 1e-3  # boxes stay at least 2 mm thick
EVALS = 300  # Powell evaluations per primitive parameter block

# ------------------------------------------------------------ primitives
# A primitive is (kind, parameters) with kind box (centre, log half size, rotation vector),
# capsule (end a, end b, log radius), cylinder (centre, log radius, log half length, rotation vector).
SIZES = {"box": 9, "capsule": 7, "cylinder": 8}


def solids(kinds: list[str], x: np.ndarray) -> list[tuple]:
    """Primitives as solids: ("box", c, half, R), ("cyl", c, r, half_length, R), ("sph", c, r)."""
    out, i = [], 0
    for kind in kinds:
        p = x[i : i + SIZES[kind]]
        i += SIZES[kind]
        if kind == "box":
            out.append(("box", p[0:3], MIN_HALF + np.exp(p[3:6]), Rotation.from_rotvec(p[6:9]).as_matrix()))
        elif kind == "cylinder":
            out.append(("cyl", p[0:3], np.exp(p[3]), np.exp(p[4]), Rotation.from_rotvec(p[5:8]).as_matrix()))
        else:
            a, b, r = p[0:3], p[3:6], np.exp(p[6])
            out += [
                ("cyl", (a + b) / 2, r, np.linalg.norm(b - a) / 2, frame_along(b - a)),
                ("sph", a, r),
                ("sph", b, r),
            ]
    return out


def frame_along(d: np.ndarray) -> np.ndarray:
    z = d / max(np.linalg.norm(d), 1e-12)
    h = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = h - z * (h @ z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], 1)


def inside(s: tuple, p: np.ndarray, margin: float = 5e-4) -> np.ndarray:
    """Whether points lie inside a solid by more than `margin` (dexwm-kin's INTERIOR_MARGIN)."""
    if s[0] == "box":
        return np.all(np.abs((p - s[1]) @ s[3]) < s[2] - margin, axis=1)
    if s[0] == "cyl":
        q = (p - s[1]) @ s[4]
        return (np.abs(q[:, 2]) < s[3] - margin) & (np.hypot(q[:, 0], q[:, 1]) < s[2] - margin)
    return np.linalg.norm(p - s[1], axis=1) < s[2] - margin


def surface(shapes: list[tuple]) -> np.ndarray:
    """Area-uniform samples (fixed seed) on the union's surface: samples inside another solid drop."""
    rng = np.random.default_rng(0)
    parts = []
    for s in shapes:
        if s[0] == "box":
            pts = []
            for ax in range(3):
                u, v = [k for k in range(3) if k != ax]
                n = max(1, round(4 * s[2][u] * s[2][v] * DENSITY))
                for sign in (-1.0, 1.0):
                    q = np.zeros((n, 3))
                    q[:, [u, v]] = rng.uniform(-1, 1, (n, 2)) * s[2][[u, v]]
                    q[:, ax] = sign * s[2][ax]
                    pts.append(q)
            parts.append(np.concatenate(pts) @ s[3].T + s[1])
        elif s[0] == "cyl":
            r, hl = s[2], s[3]
            n = max(1, round(4 * math.pi * r * hl * DENSITY))
            a, z = rng.uniform(0, 2 * math.pi, n), rng.uniform(-hl, hl, n)
            pts = [np.stack([r * np.cos(a), r * np.sin(a), z], 1)]
            m = max(1, round(math.pi * r * r * DENSITY))
            for sign in (-1.0, 1.0):
                rr, a = r * np.sqrt(rng.uniform(0, 1, m)), rng.uniform(0, 2 * math.pi, m)
                pts.append(np.stack([rr * np.cos(a), rr * np.sin(a), np.full(m, sign * hl)], 1))
            parts.append(np.concatenate(pts) @ s[4].T + s[1])
        else:
            v = rng.normal(size=(max(1, round(4 * math.pi * s[2] ** 2 * DENSITY)), 3))
            parts.append(v / np.linalg.norm(v, axis=1, keepdims=True) * s[2] + s[1])
    kept = []
    for k, p in enumerate(parts):
        buried = np.zeros(len(p), bool)
        for j, s in enumerate(shapes):
            if j != k:
                buried |= inside(s, p)
        kept.append(p[~buried])
    return np.concatenate(kept)


# ------------------------------------------------------------ files
def load_cloud(path: Path) -> tuple[np.ndarray, np.ndarray]:
    rows = [line.split() for line in path.read_text().splitlines()]
    return np.array([[float(v) for v in r[:3]] for r in rows]), np.array([r[3] for r in rows])


def vendor_moving_joints(path: Path) -> dict[str, str | None]:
    """Each vendor link's nearest non-fixed joint toward the root (None: rigid with the root)."""
    root = ET.parse(path).getroot()
    up = {
        j.find("child").get("link"): (j.find("parent").get("link"), j.get("name"), j.get("type"))
        for j in root.findall("joint")
    }

    def moving(link: str) -> str | None:
        while link in up:
            parent, name, kind = up[link]
            if kind != "fixed":
                return name
            link = parent
        return None

    return {link.get("name"): moving(link.get("name")) for link in root.findall("link")}


def builtin(name: str) -> generate.HandDef:
    """A built-in hand as generate.py makes it, measured shapes included."""
    h = next(h for h in (make() for make in generate.HANDS) if h.name == name)
    generate.apply_measured(h)
    return h


def moving_joint(h: generate.HandDef, link: str) -> str | None:
    """The nearest non-fixed joint between `link` and the root of a built-in hand."""
    by_link = {j.link: j for j in h.joints}
    while link in by_link:
        if by_link[link].axis is not None:
            return by_link[link].name
        link = by_link[link].parent
    return None


def current_shapes(h: generate.HandDef, link: str) -> tuple[list[str], np.ndarray]:
    """A built-in link's shapes (root frame, zero pose) as fit parameters."""
    kinds, x = [], []
    for s in h.shapes.get(link, []):
        c = np.array(s.centre)
        if s.kind == "box":
            rot = Rotation.from_matrix(np.array(generate.frame_along(s.axis, s.hint)))
            kinds.append("box")
            x += [*c, *np.log(np.maximum(np.array(s.size) / 2 - MIN_HALF, 1e-4)), *rot.as_rotvec()]
        elif s.kind == "cylinder":
            rot = Rotation.from_matrix(np.array(generate.frame_along(s.axis, s.hint)))
            kinds.append("cylinder")
            x += [*c, math.log(s.size[0]), math.log(s.size[1] / 2), *rot.as_rotvec()]
        else:  # a capsule; a sphere is one of (almost) no length
            radius, length = (s.size[0], 2e-4) if s.kind == "sphere" else s.size
            half = np.array(generate.unit(s.axis)) * length / 2
            kinds.append("capsule")
            x += [*(c - half), *(c + half), math.log(radius)]
    return kinds, np.array(x, float)


def rest_motion(h: generate.HandDef, link: str) -> tuple[np.ndarray, np.ndarray]:
    """The rigid motion (R, t) of `link` from q = 0 to the vendor test's zero pose, which clamps
    zero into each joint's limits (Allegro's thumb base sits at 0.263 rad): the product of
    exponentials of the clamped joints on its path from the root."""
    by_link = {j.link: j for j in h.joints}
    path = []
    while link in by_link:
        path.append(by_link[link])
        link = by_link[link].parent
    rot, t = np.eye(3), np.zeros(3)
    for j in reversed(path):  # root first: x = T1 T2 ... x0
        angle = min(max(0.0, j.lower), j.upper) if j.axis is not None and j.mimic is None else 0.0
        if angle:
            r = Rotation.from_rotvec(angle * np.array(generate.unit(j.axis))).as_matrix()
            p = np.array(j.pos)
            rot, t = rot @ r, rot @ (p - r @ p) + t
    return rot, t


def cluster_boxes(points: np.ndarray, k: int) -> tuple[list[str], np.ndarray]:
    """k boxes: the principal-axes bounding box of each k-means cluster."""
    _, label = kmeans2(points, k, seed=1, minit="++")
    kinds, x = [], []
    for c in range(k):
        p = points[label == c]
        if len(p) < 8:
            continue
        m = p.mean(0)
        r = np.linalg.svd(p - m, full_matrices=False)[2].T
        if np.linalg.det(r) < 0:
            r[:, 2] *= -1
        q = (p - m) @ r
        lo, hi = q.min(0), q.max(0)
        kinds.append("box")
        x += [
            *(m + r @ ((lo + hi) / 2)),
            *np.log(np.maximum((hi - lo) / 2 - MIN_HALF, 1e-4)),
            *Rotation.from_matrix(r).as_rotvec(),
        ]
    return kinds, np.array(x, float)


# ------------------------------------------------------------ fitting
def fit_link(
    target: np.ndarray, candidates: list[tuple[str, list[str], np.ndarray]]
) -> tuple[str, list[str], np.ndarray, float, float]:
    tree = cKDTree(target)

    def chamfer(kinds: list[str], x: np.ndarray) -> float:
        s = surface(solids(kinds, x))
        if len(s) < 10:
            return 1.0
        return tree.query(s)[0].mean() + cKDTree(s).query(target)[0].mean()

    best = None
    for tag, kinds, x0 in candidates:
        if not kinds:
            continue
        start = chamfer(kinds, x0)
        r = minimize(
            lambda x, kinds=kinds: chamfer(kinds, x),
            x0,
            method="Powell",
            options=dict(maxfev=EVALS * len(kinds), xtol=1e-4, ftol=1e-6),
        )
        print(f"    {tag:8s} {len(kinds)} shapes: {start * 1e3:6.2f} -> {r.fun * 1e3:5.2f} mm", flush=True)
        score = r.fun + PENALTY * len(kinds)
        if best is None or score < best[0]:
            best = (score, tag, kinds, r.x, r.fun, start)
    return best[1], best[2], best[3], best[4], best[5]


def to_clamped(h: generate.HandDef, link: str, kinds: list[str], x: np.ndarray) -> np.ndarray:
    """Fit parameters of shapes at q = 0 moved to the test's zero pose."""
    turn, t = rest_motion(h, link)
    x, i = x.copy(), 0
    for kind in kinds:
        if kind == "capsule":
            x[i : i + 3], x[i + 3 : i + 6] = turn @ x[i : i + 3] + t, turn @ x[i + 3 : i + 6] + t
        else:
            k = 6 if kind == "box" else 5
            x[i : i + 3] = turn @ x[i : i + 3] + t
            x[i + k : i + k + 3] = Rotation.from_matrix(
                turn @ Rotation.from_rotvec(x[i + k : i + k + 3]).as_matrix()
            ).as_rotvec()
        i += SIZES[kind]
    return x


def entries(h: generate.HandDef, kinds: list[str], x: np.ndarray, link: str) -> list[tuple]:
    """measured.py entries, moved back from the test's zero pose to q = 0."""
    forward, t = rest_motion(h, link)
    turn = forward.T
    move = lambda p: turn @ (np.asarray(p) - t)  # noqa: E731
    r4 = lambda v: tuple(round(float(c), 4) + 0.0 for c in v)  # noqa: E731
    out, i = [], 0
    for kind in kinds:
        p = x[i : i + SIZES[kind]]
        i += SIZES[kind]
        if kind == "capsule":
            out.append(("capsule", r4(move(p[0:3])), r4(move(p[3:6])), round(math.exp(p[6]), 4)))
            continue
        s = solids([kind], p)[0]
        if kind == "box":
            rot = turn @ s[3]
            out.append(("box", r4(move(s[1])), r4(2 * s[2]), r4(rot[:, 2]), r4(rot[:, 0])))
        else:
            out.append(
                ("cylinder", r4(move(s[1])), round(float(s[2]), 4), round(float(2 * s[3]), 4), r4((turn @ s[4])[:, 2]))
            )
    return out


def write_measured(measured: dict, scores: dict) -> None:
    lines = [
        '"""Link geometry measured on the vendors\' visual meshes by measure.py (do not edit by hand).',
        "",
        'Root-frame coordinates at the zero pose, metres. Entries: ("box", centre, size, axis, hint),',
        '("capsule", a, b, radius), ("cylinder", centre, radius, length, axis). The comment after each',
        "link is the fit's symmetric Chamfer distance to the vendor link's surface.",
        '"""',
        "",
        "MEASURED = {",
    ]
    for hand in VENDOR:
        if hand not in measured:
            continue
        lines.append(f'    "{hand}": {{')
        for link, shapes in measured[hand].items():
            score = scores.get((hand, link))
            lines.append(f'        "{link}": [' + (f"  # {score * 1e3:.2f} mm" if score is not None else ""))
            lines += [f"            {s!r}," for s in shapes]
            lines.append("        ],")
        lines.append("    },")
    lines.append("}")
    (HERE / "measured.py").write_text("\n".join(lines) + "\n")


def previous_scores() -> dict:
    """The per-link scores recorded in measured.py's comments."""
    scores, hand = {}, None
    for line in (HERE / "measured.py").read_text().splitlines() if (HERE / "measured.py").exists() else []:
        s = line.strip()
        if s.endswith("{") and s.startswith('"') and s.count('"') == 2:
            hand = s.split('"')[1]
        elif s.startswith('"') and "# " in s and " mm" in s:
            scores[(hand, s.split('"')[1])] = float(s.split("# ")[1].split(" mm")[0]) * 1e-3
    return scores


def measure_hand(job: tuple[str, Path, list[str] | None, dict]) -> tuple[str, dict, dict]:
    """Fits every link of one hand; returns its entries and scores (better than recorded ones only)."""
    hand, dumps, links, root_only, recorded = job
    h = builtin(hand)
    vendor_joint = vendor_moving_joints(SHARED / VENDOR[hand])
    vendor, vendor_link = load_cloud(dumps / f"{hand}_vendor_dense.xyz")
    ours = {link: moving_joint(h, link) for link in h.shapes}
    by_joint = {j: l for l, j in ours.items()}
    owner = np.array([by_joint.get(vendor_joint.get(v)) for v in vendor_link])
    found, scores = {}, {}
    for link in links or [l for l in ours if ours[l] is None or not root_only]:
        target = vendor[owner == link]
        if len(target) < 30:
            print(f"{hand} {link}: {len(target)} vendor points, kept as is", flush=True)
            continue
        print(f"{hand} {link}: {len(target)} vendor points", flush=True)
        kinds, x = current_shapes(h, link)
        candidates = [("current", kinds, to_clamped(h, link, kinds, x))]
        ks = (3, 4, 5) if ours[link] is None else (1, 2, 3)
        if ours[link] is None and hand in PALM_STARTS:
            start = [
                ("cylinder", [*c, math.log(sz[0]), math.log(sz[1] / 2), *rv])
                if len(sz) == 2
                else ("box", [*c, *np.log(np.maximum(np.array(sz) / 2 - MIN_HALF, 1e-4)), *rv])
                for c, sz, rv in PALM_STARTS[hand]
            ]
            candidates.append(("hand-made", [k for k, _ in start], np.array([v for _, p in start for v in p], float)))
        candidates += [(f"k-means {k}", *cluster_boxes(target, k)) for k in ks]
        tag, kinds, x, score, start = fit_link(target, candidates)
        if link in recorded and recorded[link] <= score:
            print(f"{hand} {link}: kept the recorded fit ({recorded[link] * 1e3:.2f} mm)", flush=True)
            continue
        print(f"{hand} {link}: {tag}, {start * 1e3:.2f} -> {score * 1e3:.2f} mm", flush=True)
        found[link], scores[link] = entries(h, kinds, x, link), score
    return hand, found, scores


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dumps", type=Path, help="DEXWM_DUMP_DIR of the vendor test")
    ap.add_argument("--hand", action="append", help="hands to measure (default: all six)")
    ap.add_argument("--link", action="append", help="links to measure (default: all with vendor geometry)")
    ap.add_argument("--root-only", action="store_true", help="only the links rigid with the root (palms)")
    ap.add_argument("--jobs", type=int, default=2, help="hands measured at once")
    args = ap.parse_args()
    measured: dict = {}
    if (HERE / "measured.py").exists():
        measured = ast.literal_eval((HERE / "measured.py").read_text().split("MEASURED = ", 1)[1])
    scores = previous_scores()
    hands = args.hand or list(VENDOR)
    jobs = [
        (h, args.dumps, args.link, args.root_only, {l: s for (hh, l), s in scores.items() if hh == h}) for h in hands
    ]
    with multiprocessing.Pool(args.jobs) as pool:
        for hand, found, found_scores in pool.imap_unordered(measure_hand, jobs):
            measured.setdefault(hand, {}).update(found)
            scores.update({(hand, l): s for l, s in found_scores.items()})
            write_measured(measured, scores)


if __name__ == "__main__":
    main()
