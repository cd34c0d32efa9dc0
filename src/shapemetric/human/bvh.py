"""BVH motion files: read, write, and convert between channel values and joint rotations.

A BVH file has a HIERARCHY (joints in depth-first order, each with an OFFSET from its parent,
a CHANNELS list and optional End Site) and a MOTION section (``Frames:``, ``Frame Time:`` in
seconds, then one line of channel values a frame, in the joints' order).

Conventions (those of the format, as Blender and the CMU conversions use them):

- Angles in the file are degrees; lengths are in the file's unit (CMU files: 1/0.45 inch).
- A joint's rotation channels, read left to right, are multiplied left to right: channels
  ``Zrotation Yrotation Xrotation`` mean the local rotation ``R = Rz(z) @ Ry(y) @ Rx(x)``
  acting on column vectors, i.e. intrinsic rotations in that order, which is scipy's
  uppercase sequence ``"ZYX"`` (``Rotation.from_euler("ZYX", [z, y, x], degrees=True)``).
  A joint may have 0 to 3 rotation channels (its axes in any order) and 0 to 3 position
  channels.
- A point ``p`` in joint ``j``'s frame is at ``t_parent + G_parent @ (offset_j + d_j + R_j @ p)``
  in the world (`shapemetric.human.kinematics`), ``d_j`` being the joint's position channel
  values (usually only the root has them: its translation).
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from shapemetric.errors import InvalidInputError
from shapemetric.files import atomic_path
from shapemetric.human.kinematics import check_parents, end_site_positions, global_transforms

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
_CANONICAL = {name.lower(): name for name in POSITION_CHANNELS + ROTATION_CHANNELS}
_AXES = "XYZ"


def euler_order(channels) -> str:
    """The scipy intrinsic sequence of a channel list's rotations (``"ZYX"``); ``""`` if none."""
    return "".join(c[0].upper() for c in channels if c.endswith("rotation"))


def complete_order(order: str) -> str:
    """A 1-3 axis order completed by appending the missing axes (``"ZX"`` -> ``"ZXY"``)."""
    return order + "".join(a for a in _AXES if a not in order)


@dataclass(eq=False)
class Skeleton:
    """A joint tree as a BVH HIERARCHY describes it.

    names (J,) joint names; parents (J,) int, -1 for the root (joint 0), joints in depth-first
    order (each joint's subtree follows it, as in a BVH file); offsets (J,3) joint positions
    in the parent's frame (the root's: in the world); channels (J,) per-joint channel names,
    e.g. ``("Zrotation", "Yrotation", "Xrotation")``; end_sites (J,) a joint's End Site offset
    (3,) or None.
    """

    names: tuple
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple
    end_sites: tuple

    def __post_init__(self):
        self.names = tuple(str(n) for n in self.names)
        self.parents = check_parents(self.parents)
        self.offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1, 3)
        self.channels = tuple(tuple(_canonical_channel(c) for c in ch) for ch in self.channels)
        self.end_sites = tuple(
            None if site is None else np.asarray(site, dtype=np.float64).reshape(3)
            for site in self.end_sites
        )
        n = len(self.parents)
        for what, items in (
            ("names", self.names),
            ("offsets", self.offsets),
            ("channels", self.channels),
            ("end_sites", self.end_sites),
        ):
            if len(items) != n:
                raise InvalidInputError(f"skeleton has {n} joints but {len(items)} {what}")
        for name, ch in zip(self.names, self.channels, strict=True):
            if not name or any(c.isspace() for c in name):
                raise InvalidInputError(f"joint name {name!r} is empty or has white space")
            problem = _channel_problem(ch)
            if problem:
                raise InvalidInputError(f"joint {name}: {problem}")
        bad = _not_depth_first(self.parents)
        if bad is not None:
            raise InvalidInputError(
                f"joint {self.names[bad]} is out of depth-first order: a BVH hierarchy lists each "
                "joint's subtree right after it"
            )
        self._start = np.concatenate([[0], np.cumsum([len(c) for c in self.channels])])

    def children(self) -> list[list[int]]:
        """Each joint's children, in order."""
        out: list[list[int]] = [[] for _ in range(self.n_joints)]
        for j in range(1, self.n_joints):
            out[int(self.parents[j])].append(j)
        return out

    @property
    def n_joints(self) -> int:
        return len(self.parents)

    @property
    def n_channels(self) -> int:
        """C, the number of values a frame."""
        return int(self._start[-1])

    def channel_slice(self, joint: int) -> slice:
        """Columns of joint ``joint``'s channels in a (F, C) value array."""
        return slice(int(self._start[joint]), int(self._start[joint + 1]))

    def rotation_order(self, joint: int) -> str:
        """The joint's rotation channels as a scipy intrinsic sequence (``"ZYX"``); ``""``: none."""
        return euler_order(self.channels[joint])

    def same_hierarchy(self, other: Skeleton) -> bool:
        """True if joint names, parents and channels agree (offsets and end sites may differ)."""
        return (
            self.names == other.names
            and np.array_equal(self.parents, other.parents)
            and self.channels == other.channels
        )

    def rotation_groups(self):
        """Joints grouped by rotation order: list of (order, joints (G,), value columns (G,k))."""
        groups: dict[str, tuple[list, list]] = {}
        for j, ch in enumerate(self.channels):
            order = euler_order(ch)
            if not order:
                continue
            start = int(self._start[j])
            cols = [start + i for i, c in enumerate(ch) if c.endswith("rotation")]
            joints, columns = groups.setdefault(order, ([], []))
            joints.append(j)
            columns.append(cols)
        return [(o, np.array(js), np.array(cs)) for o, (js, cs) in groups.items()]


def _not_depth_first(parents) -> int | None:
    """The first joint out of depth-first order, or None: each joint's parent must be on the
    path from the root to the joint before it."""
    path = [0]
    for j in range(1, len(parents)):
        while path and path[-1] != parents[j]:
            path.pop()
        if not path:
            return j
        path.append(j)
    return None


def _canonical_channel(name: str) -> str:
    canonical = _CANONICAL.get(str(name).lower())
    if canonical is None:
        raise InvalidInputError(f"unknown channel name {name!r}")
    return canonical


def _channel_problem(channels) -> str | None:
    rotations = [c for c in channels if c.endswith("rotation")]
    positions = [c for c in channels if c.endswith("position")]
    if len(set(rotations)) != len(rotations):
        return f"bad Euler order: a rotation axis repeats in {' '.join(channels)}"
    if len(set(positions)) != len(positions):
        return f"a position axis repeats in {' '.join(channels)}"
    return None


@dataclass(eq=False)
class Motion:
    """A BVH clip: skeleton, channel values (F,C) float64 exactly as in the file (degrees and
    file units), frame_time in seconds."""

    skeleton: Skeleton
    values: np.ndarray
    frame_time: float

    def __post_init__(self):
        self.values = np.asarray(self.values, dtype=np.float64)
        c = self.skeleton.n_channels
        if self.values.ndim != 2 or self.values.shape[1] != c:
            raise InvalidInputError(f"values should have shape (F, {c}), have {self.values.shape}")
        self.frame_time = float(self.frame_time)
        if not (math.isfinite(self.frame_time) and self.frame_time > 0):
            raise InvalidInputError(f"frame time should be > 0 seconds, is {self.frame_time}")

    @property
    def n_frames(self) -> int:
        return len(self.values)

    @property
    def fps(self) -> float:
        """Frames per second, 1 / frame_time."""
        return 1.0 / self.frame_time

    def local_rotations(self) -> np.ndarray:
        """Local joint rotation matrices (F,J,3,3); identity where a joint has no rotation."""
        return rotations_from_values(self.skeleton, self.values)

    def root_translation(self) -> np.ndarray:
        """The root's position channel values (F,3) in file units; 0 for an axis it lacks."""
        return self._position_channels(0)

    def local_translations(self) -> np.ndarray:
        """Joint positions in the parent's frame (F,J,3): offsets plus position channel values."""
        f, j = self.n_frames, self.skeleton.n_joints
        out = np.broadcast_to(self.skeleton.offsets, (f, j, 3)).copy()
        for joint, ch in enumerate(self.skeleton.channels):
            if any(c.endswith("position") for c in ch):
                out[:, joint] += self._position_channels(joint)
        return out

    def joint_positions(self, end_sites: bool = False):
        """Global joint positions (F,J,3); with ``end_sites``, also the end sites' (F,E,3)."""
        g, t = global_transforms(
            self.local_translations(), self.skeleton.parents, self.local_rotations()
        )
        if not end_sites:
            return t
        return t, end_site_positions(g, t, self.skeleton.end_sites)

    def _position_channels(self, joint: int) -> np.ndarray:
        out = np.zeros((self.n_frames, 3))
        sl = self.skeleton.channel_slice(joint)
        for i, c in enumerate(self.skeleton.channels[joint]):
            if c.endswith("position"):
                out[:, _AXES.index(c[0])] = self.values[:, sl.start + i]
        return out


def rotations_from_values(skeleton: Skeleton, values) -> np.ndarray:
    """Local rotation matrices (F,J,3,3) from channel values (F,C) in degrees."""
    values = np.asarray(values, dtype=np.float64)
    f, n = len(values), skeleton.n_joints
    out = np.broadcast_to(np.eye(3), (f, n, 3, 3)).copy()
    for order, joints, cols in skeleton.rotation_groups():
        angles = values[:, cols].reshape(-1, len(order))
        matrices = Rotation.from_euler(order, angles, degrees=True).as_matrix()
        out[:, joints] = matrices.reshape(f, len(joints), 3, 3)
    return out


def motion_from_rotations(
    skeleton: Skeleton,
    rotations,
    root_translation,
    frame_time: float,
    *,
    atol: float = 1e-6,
    project: bool = False,
) -> Motion:
    """A Motion whose channels hold ``rotations`` (F,J,3,3) as Euler angles in each joint's order.

    root_translation (F,3) in skeleton units goes to the root's position channels (None: zeros);
    other position channels are written as 0. A joint without rotation channels must have the
    identity rotation, one with 1 or 2 rotation channels a rotation those axes can express, both
    to ``atol`` radians; else InvalidInputError, or with ``project`` the rotation the joint's
    channels can hold is written (its missing Euler angles dropped).
    """
    rotations = np.asarray(rotations, dtype=np.float64)
    n = skeleton.n_joints
    if rotations.ndim != 4 or rotations.shape[1:] != (n, 3, 3):
        raise InvalidInputError(
            f"rotations should have shape (F, {n}, 3, 3), have {rotations.shape}"
        )
    if not np.all(np.isfinite(rotations)):
        raise InvalidInputError("rotations contain NaN or infinite values")
    f = len(rotations)
    values = np.zeros((f, skeleton.n_channels))
    for order, joints, cols in skeleton.rotation_groups():
        full = complete_order(order)
        flat = Rotation.from_matrix(rotations[:, joints].reshape(-1, 3, 3))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # gimbal lock: any valid angles will do
            angles = flat.as_euler(full, degrees=True)[:, : len(order)]
        if len(order) < 3 and not project:
            kept = Rotation.from_euler(order, angles, degrees=True)
            _check_small((flat.inv() * kept).magnitude(), atol, skeleton, joints, order)
        values[:, cols.reshape(-1)] = angles.reshape(f, -1)
    fixed = [j for j in range(n) if not skeleton.rotation_order(j)]
    if fixed and not project:
        deviation = Rotation.from_matrix(rotations[:, fixed].reshape(-1, 3, 3)).magnitude()
        _check_small(deviation, atol, skeleton, np.array(fixed), "")
    if root_translation is not None:
        root_translation = np.asarray(root_translation, dtype=np.float64)
        if root_translation.shape != (f, 3):
            raise InvalidInputError(
                f"root_translation should have shape ({f}, 3), has {root_translation.shape}"
            )
        sl = skeleton.channel_slice(0)
        written = np.zeros(3, dtype=bool)
        for i, c in enumerate(skeleton.channels[0]):
            if c.endswith("position"):
                axis = _AXES.index(c[0])
                values[:, sl.start + i] = root_translation[:, axis]
                written[axis] = True
        if np.any(root_translation[:, ~written] != 0):
            raise InvalidInputError(
                f"root joint {skeleton.names[0]} has no position channel for a nonzero "
                "translation axis"
            )
    return Motion(skeleton, values, frame_time)


def _check_small(deviation, atol, skeleton, joints, order):
    deviation = deviation.reshape(-1, len(joints))
    worst = np.max(deviation, axis=0)
    bad = np.flatnonzero(worst > atol)
    if len(bad):
        name = skeleton.names[int(joints[bad[0]])]
        what = f"rotation channels {order}" if order else "no rotation channels"
        raise InvalidInputError(
            f"joint {name} has {what} but a rotation they cannot hold "
            f"({math.degrees(worst[bad[0]]):.3g} degrees off)"
        )


def resample(motion: Motion, fps: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A clip's poses at ``fps`` frames a second (None: its own rate, the frames as they are):
    local rotations (N, J, 3, 3) and root translations (N, 3) in file units.

    Frame ``k`` is at time ``k / fps`` from the clip's first frame, for every such time within
    the clip (its last frame at ``(F - 1) * frame_time``), so the motion keeps its duration to
    within one frame. Each joint's rotation is interpolated along the shortest arc between the
    two neighbouring frames (slerp), the root translation linearly.
    """
    rotations = motion.local_rotations()
    translation = motion.root_translation()
    if fps is None or fps == motion.fps:
        return rotations, translation
    if not (math.isfinite(fps) and fps > 0):
        raise InvalidInputError(f"the frame rate should be a number > 0, is {fps}")
    f, j = rotations.shape[:2]
    # output frame k sits at source frame k * step; the small slack keeps a last frame that
    # falls on the clip's end despite rounding
    step = motion.fps / fps
    n = int(math.floor((f - 1) / step + 1e-9)) + 1
    at = np.minimum(np.arange(n) * step, f - 1)
    before = np.minimum(np.floor(at).astype(int), max(f - 2, 0))
    after = np.minimum(before + 1, f - 1)
    t = (at - before)[:, None]
    r0 = Rotation.from_matrix(rotations[before].reshape(-1, 3, 3))
    r1 = Rotation.from_matrix(rotations[after].reshape(-1, 3, 3))
    arc = (r0.inv() * r1).as_rotvec().reshape(n, j, 3)
    turned = r0 * Rotation.from_rotvec((arc * t[:, :, None]).reshape(-1, 3))
    moved = translation[before] * (1 - t) + translation[after] * t
    return turned.as_matrix().reshape(n, j, 3, 3), moved


# ----------------------------------------------------------------------------------------
# reading


class _Tokens:
    """White-space separated HIERARCHY tokens with their line numbers."""

    def __init__(self, lines, source: str):
        self.items = [(tok, n) for n, line in enumerate(lines, 1) for tok in line.split()]
        self.i = 0
        self.source = source

    def error(self, message: str, line: int | None = None) -> InvalidInputError:
        where = f"line {line}: " if line is not None else ""
        return InvalidInputError(f"{self.source}: {where}{message}")

    def peek(self):
        return self.items[self.i] if self.i < len(self.items) else (None, None)

    def take(self, expected: str):
        if self.i >= len(self.items):
            raise self.error(
                f"the file ends inside the HIERARCHY (expected {expected}); truncated?"
            )
        self.i += 1
        return self.items[self.i - 1]

    def number(self, what: str) -> float:
        tok, line = self.take(what)
        try:
            value = float(tok)
        except ValueError:
            raise self.error(f"{what} value {tok!r} is not a number", line) from None
        if not math.isfinite(value):
            raise self.error(f"{what} value {tok!r} is not finite", line)
        return value


_KEYWORDS = {"joint", "end", "offset", "channels", "}", "{", "root", "motion"}


def _parse_joint(tokens: _Tokens, name: str, parent: int, out: dict) -> None:
    """Parse ``{ OFFSET ... CHANNELS ... children }`` of joint ``name`` into ``out``'s lists."""
    tok, line = tokens.take(f"'{{' after joint {name}")
    if tok != "{":
        raise tokens.error(f"expected '{{' after joint {name}, found {tok!r}", line)
    index = len(out["names"])
    out["names"].append(name)
    out["parents"].append(parent)
    out["offsets"].append(None)
    out["channels"].append(())
    out["end_sites"].append(None)
    while True:
        tok, line = tokens.take(f"'}}' closing joint {name}")
        key = tok.lower()
        if key == "offset":
            if out["offsets"][index] is not None:
                raise tokens.error(f"joint {name} has two OFFSETs", line)
            out["offsets"][index] = [tokens.number(f"joint {name} OFFSET") for _ in range(3)]
        elif key == "channels":
            count_tok, count_line = tokens.take(f"the channel count of joint {name}")
            if not count_tok.isdigit():
                raise tokens.error(
                    f"joint {name}: channel count {count_tok!r} is not a count", count_line
                )
            names = []
            for k in range(int(count_tok)):
                ch, ch_line = tokens.take(f"channel {k + 1} of joint {name}")
                if ch.lower() in _KEYWORDS:
                    raise tokens.error(
                        f"joint {name}: CHANNELS {count_tok} lists only {k} channel names", ch_line
                    )
                if ch.lower() not in _CANONICAL:
                    raise tokens.error(f"joint {name}: unknown channel name {ch!r}", ch_line)
                names.append(_CANONICAL[ch.lower()])
            problem = _channel_problem(names)
            if problem:
                raise tokens.error(f"joint {name}: {problem}", count_line)
            out["channels"][index] = tuple(names)
        elif key == "joint":
            child, _ = tokens.take(f"a joint name in joint {name}")
            _parse_joint(tokens, child, index, out)
        elif key == "end":
            _parse_end_site(tokens, name, index, out, line)
        elif tok == "}":
            break
        else:
            raise tokens.error(f"unexpected {tok!r} in joint {name}", line)
    if out["offsets"][index] is None:
        raise tokens.error(f"joint {name} has no OFFSET", line)


def _parse_end_site(tokens: _Tokens, name: str, index: int, out: dict, line: int) -> None:
    site, site_line = tokens.take("'Site' after 'End'")
    if site.lower() != "site":
        raise tokens.error(f"expected 'End Site', found 'End {site}'", site_line)
    if out["end_sites"][index] is not None:
        raise tokens.error(f"joint {name} has two End Sites", line)
    for expected in ("{", "OFFSET"):
        tok, tok_line = tokens.take(f"{expected!r} in the End Site of joint {name}")
        if tok.upper() != expected:
            raise tokens.error(
                f"End Site of joint {name}: expected {expected!r}, found {tok!r}", tok_line
            )
    offset = [tokens.number(f"End Site of joint {name} OFFSET") for _ in range(3)]
    tok, tok_line = tokens.take(f"'}}' closing the End Site of joint {name}")
    if tok != "}":
        raise tokens.error(f"End Site of joint {name}: expected '}}', found {tok!r}", tok_line)
    out["end_sites"][index] = offset


def _parse_hierarchy(lines, source: str) -> Skeleton:
    tokens = _Tokens(lines, source)
    tok, line = tokens.peek()
    if tok is None:
        raise tokens.error("empty file, not a BVH file")
    if tok.upper() != "HIERARCHY":
        raise tokens.error(f"expected 'HIERARCHY', found {tok!r}: not a BVH file", line)
    tokens.take("HIERARCHY")
    tok, line = tokens.take("ROOT")
    if tok.upper() != "ROOT":
        raise tokens.error(f"expected 'ROOT', found {tok!r}", line)
    root, _ = tokens.take("the root joint's name")
    out = {"names": [], "parents": [], "offsets": [], "channels": [], "end_sites": []}
    _parse_joint(tokens, root, -1, out)
    tok, line = tokens.peek()
    if tok is not None:
        if tok.upper() == "ROOT":
            raise tokens.error("a second ROOT: only one skeleton a file is supported", line)
        raise tokens.error(f"unexpected {tok!r} after the HIERARCHY", line)
    return Skeleton(
        out["names"],
        np.array(out["parents"]),
        np.array(out["offsets"], dtype=np.float64),
        out["channels"],
        out["end_sites"],
    )


def _header_value(lines, i: int, label: str, source: str):
    """The value after ``label:`` on the next non-blank line from ``i``; returns (text, next i)."""
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines):
        raise InvalidInputError(f"{source}: no '{label}:' line after MOTION; truncated?")
    head, colon, value = lines[i].partition(":")
    if not colon or " ".join(head.split()).lower() != label.lower():
        raise InvalidInputError(
            f"{source}: line {i + 1}: expected '{label}:', found {lines[i].strip()!r}"
        )
    return value.strip(), i + 1


def parse_bvh(text: str, source: str = "<bvh>", max_frames: int | None = None) -> Motion:
    """Parse BVH text; ``source`` names it in error messages.

    Exactly ``Frames:`` frames are read; lines after them are ignored (some exporters write one
    frame too many, e.g. assimp's Boxing_Toes.bvh). A clip declaring more than ``max_frames``
    frames is refused before its frames are read.
    """
    lines = text.splitlines()
    motion_at = next((i for i, s in enumerate(lines) if s.strip().upper() == "MOTION"), None)
    skeleton = _parse_hierarchy(lines if motion_at is None else lines[:motion_at], source)
    if motion_at is None:
        raise InvalidInputError(f"{source}: no MOTION section; truncated?")
    if skeleton.n_channels == 0:
        raise InvalidInputError(f"{source}: the hierarchy declares no channels")
    frames_text, i = _header_value(lines, motion_at + 1, "Frames", source)
    if not frames_text.isdigit():
        raise InvalidInputError(f"{source}: line {i}: 'Frames: {frames_text}' is not a frame count")
    n_frames = int(frames_text)
    if n_frames == 0:
        raise InvalidInputError(f"{source}: line {i}: the clip has zero frames")
    if max_frames is not None and n_frames > max_frames:
        raise InvalidInputError(
            f"{source}: line {i}: {n_frames} frames, more than the {max_frames} read at most "
            "(split the clip)"
        )
    time_text, i = _header_value(lines, i, "Frame Time", source)
    try:
        frame_time = float(time_text)
    except ValueError:
        frame_time = float("nan")
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise InvalidInputError(
            f"{source}: line {i}: 'Frame Time: {time_text}' is not a positive number"
        )
    rows = [(n, line.split()) for n, line in enumerate(lines[i:], i + 1) if line.strip()]
    c = skeleton.n_channels
    for k, (n, row) in enumerate(rows[:n_frames]):
        if len(row) != c:
            raise InvalidInputError(
                f"{source}: line {n}: frame {k + 1} has {len(row)} values, the channels need {c}"
                + ("; truncated?" if k == len(rows) - 1 else "")
            )
    if len(rows) < n_frames:
        raise InvalidInputError(f"{source}: truncated: {len(rows)} of {n_frames} frames")
    rows = rows[:n_frames]  # lines past the declared count are ignored, as other readers do
    try:
        values = np.array([row for _, row in rows], dtype=np.float64)
    except ValueError:
        values = None
    if values is None or not np.all(np.isfinite(values)):
        for n, row in rows:
            for tok in row:
                try:
                    ok = math.isfinite(float(tok))
                except ValueError:
                    ok = False
                if not ok:
                    raise InvalidInputError(
                        f"{source}: line {n}: value {tok!r} is not a finite number"
                    )
    return Motion(skeleton, values, frame_time)


def read_bvh(path, max_frames: int | None = None) -> Motion:
    """Read a BVH file; malformed input raises InvalidInputError naming the file and the problem
    (and a clip of more than ``max_frames`` frames, when given)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise InvalidInputError(f"{path}: no such file") from None
    except OSError as exc:
        raise InvalidInputError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    return parse_bvh(text, str(path), max_frames)


# ----------------------------------------------------------------------------------------
# writing


def _number(x: float, precision: int | None) -> str:
    return repr(x) if precision is None else f"{x:.{precision}f}"


def format_bvh(motion: Motion, precision: int | None = None) -> str:
    """BVH text of a Motion. ``precision`` None writes each value's shortest exact form
    (read back bit for bit); an int writes that many decimals."""
    sk = motion.skeleton
    children = sk.children()

    def triple(v) -> str:
        return " ".join(_number(float(x), precision) for x in v)

    lines = ["HIERARCHY"]

    def joint(j: int, depth: int) -> None:
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if j == 0 else 'JOINT'} {sk.names[j]}")
        lines.append(pad + "{")
        lines.append(f"{pad}\tOFFSET {triple(sk.offsets[j])}")
        lines.append(f"{pad}\tCHANNELS {len(sk.channels[j])} {' '.join(sk.channels[j])}".rstrip())
        for child in children[j]:
            joint(child, depth + 1)
        if sk.end_sites[j] is not None:
            site = triple(sk.end_sites[j])
            lines.extend(
                [f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {site}", f"{pad}\t}}"]
            )
        lines.append(pad + "}")

    joint(0, 0)
    lines += ["MOTION", f"Frames: {motion.n_frames}", f"Frame Time: {motion.frame_time!r}"]
    if precision is None:
        lines += [" ".join(map(repr, row)) for row in motion.values.tolist()]
    else:
        lines += [" ".join(f"{x:.{precision}f}" for x in row) for row in motion.values.tolist()]
    return "\n".join(lines) + "\n"


def write_bvh(path: str | os.PathLike, motion: Motion, precision: int | None = None) -> None:
    """Write a Motion as a BVH file, atomically (see `format_bvh` for ``precision``)."""
    text = format_bvh(motion, precision)
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
