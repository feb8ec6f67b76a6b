"""The tactile glove on the simulated hand: which slot sits where, and how a taxel reads (a glove file).

A glove file (built-in: ``human/juqiao_glove.toml``) gives, per side, every finger's 4 x 3 taxel grid (rows tip
first, columns thumb side first), the palm's rows (fingers -> wrist, thumb side first) and the bend-sensor
slots, plus where those rows sit on the hand and the sensing model ([sensing]). `load_glove` validates it and
checks it against the region layouts it names (`t2r_toolkit.sensors.layout`): a finger's rows 1-2 must be
its fingertip region T1-T5, rows 3-4 its ``<finger>_proximal`` set, the palm rows P1-P4 together, the bend
slots the layout's ``bend`` set. Slots are 1-based, as in the vendor sheet.

    glove = load_glove()                       # the built-in Juqiao file
    glove.sides["right"].fingers["index"]      # (4, 3) slots
    glove.sides["right"].palm[0]               # (12,) slots of palm row 1, thumb side first
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
from pydantic import Field

from t2r_toolkit.config import StrictModel, raise_all, read_toml, validate
from t2r_toolkit.errors import ConfigError
from t2r_toolkit.sensors.layout import TactileLayout, load_layout

if TYPE_CHECKING:
    from t2r_toolkit.synth.human.params import HumanHandParams

FINGERS = ("thumb", "index", "middle", "ring", "little")
"""Finger names, thumb..little (the order of T1-T5 and of the bend sensors)."""
SIDES = ("right", "left")
DEFAULT_GLOVE = Path(__file__).with_name("juqiao_glove.toml")
LAYOUT_DIR = Path(__file__).resolve().parents[2] / "sensors" / "layouts"
PALM_ROW_WIDTHS = (12, 15, 15, 15, 15)
"""Taxels per palm row, fingers -> wrist (the Juqiao palm grid)."""

PosFloat = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]
Fraction = Annotated[float, Field(ge=0, le=1)]
Row3 = Annotated[list[int], Field(min_length=3, max_length=3)]
Grid = Annotated[list[Row3], Field(min_length=4, max_length=4)]


class Sensing(StrictModel):
    """How a taxel turns contact force into counts (see the comments in the built-in file for the numbers)."""

    newton_per_count: PosFloat
    """Per-taxel sensitivity [N/count]."""
    kernel_sigma: PosFloat
    """[m] Gaussian spread of a contact's force over nearby taxels."""
    kernel_cutoff: PosFloat
    """[m] taxels beyond this distance from a contact do not see it."""
    kernel_depth: PosFloat = 0.005
    """[m] nor taxels whose skin plane the contact lies deeper behind than this."""
    baseline_counts: NonNeg = 1.5
    baseline_spread_counts: NonNeg = 1.5
    noise_counts: NonNeg = 0.8
    bend_rest_counts: NonNeg = 20.0
    bend_counts_per_rad: NonNeg = 40.0
    bend_noise_counts: NonNeg = 0.5


class FingerRows(StrictModel):
    """Where a finger's 4 taxel rows sit: the segment of each row and its place along it."""

    segments: Annotated[list[Literal["distal", "middle", "proximal"]], Field(min_length=4, max_length=4)]
    at: Annotated[list[Fraction], Field(min_length=4, max_length=4)]
    """Fraction of the segment's length from its distal end."""
    column_angle_deg: Annotated[float, Field(ge=0, le=80)] = 35.0


class PalmRows(StrictModel):
    rows_at: Annotated[list[Fraction], Field(min_length=5, max_length=5)]
    """Row height: fraction of the wrist -> middle-MCP length."""
    rows_span: Annotated[list[Annotated[list[Fraction], Field(min_length=2, max_length=2)]],
                         Field(min_length=5, max_length=5)]
    """Each row's extent across the palm, fractions of its width from the thumb-side edge."""


class SideSlots(StrictModel):
    fingers: dict[str, Grid]
    bend: Annotated[list[int], Field(min_length=5, max_length=5)]
    palm: Annotated[list[Annotated[list[int], Field(min_length=2, max_length=2)]], Field(min_length=5, max_length=5)]
    """Palm rows as ``[thumb-side slot, little-side slot]``, inclusive, consecutive slot numbers."""


class Layouts(StrictModel):
    """The region layouts (files in ``t2r_toolkit/sensors/layouts/`` or absolute paths) the slots must match."""

    right: str
    left: str


class GloveFile(StrictModel):
    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    device: str
    description: str = ""
    num_slots: Annotated[int, Field(gt=0)]
    layouts: Layouts
    sensing: Sensing
    fingers: FingerRows
    thumb: FingerRows
    palm: PalmRows
    right: SideSlots
    left: SideSlots


@dataclass(frozen=True)
class GloveSide:
    """One side's slots (1-based). ``fingers[name]`` is ``(4, 3)``: rows tip first, columns thumb side first."""

    side: str
    fingers: Mapping[str, np.ndarray]
    palm: tuple[np.ndarray, ...]
    """Palm rows fingers -> wrist, each thumb side first: widths 12, 15, 15, 15, 15."""
    bend: np.ndarray
    """(5,) bend-sensor slots, thumb..little."""
    layout: TactileLayout

    @property
    def pressure_slots(self) -> np.ndarray:
        """Every pressure taxel's slot: fingers thumb..little (row-major), then the palm rows."""
        return np.concatenate([*(self.fingers[f].ravel() for f in FINGERS), *self.palm])

    @property
    def real_slots(self) -> np.ndarray:
        """The slots that carry a sensor (pressure taxels and bend sensors); every other slot reads 0."""
        return np.concatenate([self.pressure_slots, self.bend])


@dataclass(frozen=True)
class Glove:
    """A loaded glove file."""

    name: str
    num_slots: int
    sensing: Sensing
    finger_rows: FingerRows
    thumb_rows: FingerRows
    palm_rows: PalmRows
    sides: Mapping[str, GloveSide]
    file: Path


def load_glove(path: Path | str = DEFAULT_GLOVE) -> Glove:
    """Read, validate and cross-check a glove file; every problem is a `ConfigError` naming file and field."""
    path = Path(str(path))
    spec = validate(GloveFile, read_toml(path, "glove file"), path)
    problems: list[tuple[str, str]] = []
    problems += [(f"thumb.segments[{i}]", "the thumb has no middle phalanx; expected distal or proximal")
                 for i, seg in enumerate(spec.thumb.segments) if seg == "middle"]
    sides = {}
    for side in SIDES:
        layout_path = Path(getattr(spec.layouts, side))
        layout_path = layout_path if layout_path.is_absolute() else LAYOUT_DIR / layout_path
        layout = load_layout(layout_path)
        slots: SideSlots = getattr(spec, side)
        found, side_problems = _side(side, slots, layout, spec.num_slots)
        problems += side_problems
        sides[side] = found
    raise_all([ConfigError(path.name, f, m) for f, m in problems])
    return Glove(spec.name, spec.num_slots, spec.sensing, spec.fingers, spec.thumb, spec.palm,
                 MappingProxyType(sides), path.resolve())


def _side(side: str, slots: SideSlots, layout: TactileLayout, num_slots: int) -> tuple[GloveSide, list]:
    problems: list[tuple[str, str]] = []
    fingers = {}
    unknown = [f for f in slots.fingers if f not in FINGERS]
    problems += [(f"{side}.fingers.{f}", f"unknown finger; expected one of {', '.join(FINGERS)}") for f in unknown]
    missing = [f for f in FINGERS if f not in slots.fingers]
    if missing:
        problems.append((f"{side}.fingers", f"missing finger(s) {', '.join(missing)}"))
    lname = layout.file.name

    def layout_set(indices) -> set[int]:
        return {int(i) + 1 for i in indices}  # the layout's 0-based indices as 1-based slots

    for k, finger in enumerate(FINGERS):
        if finger not in slots.fingers:
            continue
        grid = np.array(slots.fingers[finger], np.intp)
        fingers[finger] = _readonly(grid)
        tip, proximal = set(grid[:2].ravel().tolist()), set(grid[2:].ravel().tolist())
        region = f"T{k + 1}"
        if tip != layout_set(layout.slot_index[region]):
            want = sorted(layout_set(layout.slot_index[region]))
            problems.append((f"{side}.fingers.{finger}", f"rows 1-2 {sorted(tip)} are not {lname}'s region {region} {want}"))
        aux = f"{finger}_proximal"
        if aux not in layout.auxiliary_index:
            problems.append((f"{side}.fingers.{finger}", f"{lname} has no auxiliary set {aux!r} for rows 3-4"))
        elif proximal != layout_set(layout.auxiliary_index[aux]):
            want = sorted(layout_set(layout.auxiliary_index[aux]))
            problems.append((f"{side}.fingers.{finger}", f"rows 3-4 {sorted(proximal)} are not {lname}'s {aux} {want}"))
    palm = []
    for r, ((first, last), width) in enumerate(zip(slots.palm, PALM_ROW_WIDTHS)):
        step = 1 if last >= first else -1
        row = np.arange(first, last + step, step, dtype=np.intp)
        if len(row) != width:
            problems.append((f"{side}.palm[{r}]", f"{first}..{last} is {len(row)} slots; palm row {r + 1} has {width}"))
        palm.append(_readonly(row))
    palm_set = set(np.concatenate(palm).tolist())
    layout_palm = set().union(*(layout_set(layout.slot_index[p]) for p in ("P1", "P2", "P3", "P4")))
    if palm_set != layout_palm:
        message = (f"the palm rows are not {lname}'s P1-P4: only in the glove file {sorted(palm_set - layout_palm)}, "
                   f"only in the layout {sorted(layout_palm - palm_set)}")
        problems.append((f"{side}.palm", message))
    bend = _readonly(np.array(slots.bend, np.intp))
    want_bend = [int(i) + 1 for i in layout.auxiliary_index.get("bend", ())]
    if "bend" in layout.auxiliary_index and list(bend) != want_bend:
        problems.append((f"{side}.bend", f"{list(bend)} is not {lname}'s bend set {want_bend}"))
    every = np.concatenate([*(g.ravel() for g in fingers.values()), *palm, bend])
    if every.size and (every.min() < 1 or every.max() > num_slots):
        problems.append((side, f"slots must be in 1..{num_slots} (1-based)"))
    values, counts = np.unique(every, return_counts=True)
    if (counts > 1).any():
        problems.append((side, f"slot(s) {values[counts > 1].tolist()} placed twice"))
    return GloveSide(side, MappingProxyType(fingers), tuple(palm), bend, layout), problems


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


# -- where the taxels sit on the simulated hand -------------------------------------------------------
@dataclass(frozen=True)
class TaxelPlace:
    """One taxel site: its body, its position in that body's frame of the RIGHT hand [m], and its slot."""

    site: str
    body: str
    pos: tuple[float, float, float]
    slot: int
    """1-based vendor slot."""
    part: str
    """``thumb`` .. ``little`` or ``palm``."""
    row: int
    """1-based: finger rows tip first, palm rows fingers first."""
    col: int
    """1-based, thumb side first (the thumb's own columns: from its local +y side)."""


def place_taxels(params: HumanHandParams, side: GloveSide, glove: Glove) -> list[TaxelPlace]:
    """Every pressure taxel of ``side`` on the palmar skin of ``params``'s hand (scaled, right-hand frame)."""
    s = params.scale
    out: list[TaxelPlace] = []
    for f, finger in enumerate(FINGERS):
        rows = glove.thumb_rows if finger == "thumb" else glove.finger_rows
        if finger == "thumb":
            segs = {"proximal": 1, "distal": 2}
            lengths, radii = params.thumb_lengths, params.thumb_radii
        else:
            segs = {"proximal": 0, "middle": 1, "distal": 2}
            lengths, radii = params.finger_lengths[f - 1], params.finger_radii[f - 1]
        phi = np.deg2rad(rows.column_angle_deg) * np.array([1.0, 0.0, -1.0])
        for r, (seg, at) in enumerate(zip(rows.segments, rows.at)):
            k = segs[seg]  # load_glove refused a thumb row on a "middle" phalanx
            L, rad = lengths[k] * s, radii[k] * s
            for c in range(3):
                slot = int(side.fingers[finger][r, c])
                pos = (float(rad * np.cos(phi[c])), float(rad * np.sin(phi[c])), float(L * (1.0 - at)))
                out.append(TaxelPlace(f"taxel_{finger}_r{r + 1}c{c + 1}_s{slot}", f"{finger}_{seg}", pos, slot,
                                      finger, r + 1, c + 1))
    x = (params.palm_palmar_offset + params.palm_thickness / 2) * s
    for r, (row, at, (a, b)) in enumerate(zip(side.palm, glove.palm_rows.rows_at, glove.palm_rows.rows_span)):
        z = at * params.mcp[1][2] * s
        for c, slot in enumerate(row):
            frac = a + (b - a) * c / (len(row) - 1)
            y = (params.palm_thumb_edge - params.palm_width * frac) * s
            out.append(TaxelPlace(f"taxel_palm_r{r + 1}c{c + 1:02d}_s{int(slot)}", "palm", (x, float(y), float(z)),
                                  int(slot), "palm", r + 1, c + 1))
    return out
