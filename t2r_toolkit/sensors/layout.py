"""Tactile layouts: glove taxel slots -> semantic regions, and binary contact for glove and robot.

A layout file (``sensors/layouts/juqiao_right.toml``; format in ``docs/tactile-layouts.md``) maps the
glove's taxel slots to the paper's semantic regions T1-T5 (fingertips thumb..little) and P1-P4 (palm
quadrants), each with a reduction and a threshold group. `load_layout` validates it and builds a
`TactileLayout`:

    layout = load_layout("juqiao_right.toml")
    values = layout.region_values(taxels)                      # (T, 9) [counts], T1..T5, P1..P4
    thresholds = calibrate_thresholds(layout, taxels[find_unloaded_stretch(taxels)])
    contact = binarize(layout, taxels, thresholds)             # (T, 9) bool

The robot side (TwinTac/FSR channels -> the hand's regions) is `t2r_toolkit.sensors.robot_tactile`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Literal, get_args

import numpy as np
from pydantic import Field

from t2r_toolkit.errors import ConfigError, T2RError, UnknownNameError
from t2r_toolkit.config import StrictModel, raise_all, read_toml, validate
from t2r_toolkit.hands.spec import HUMAN_REGIONS

Reduction = Literal["max", "mean", "sum", "top3mean"]
"""How a region's taxels become one value: their max, mean, sum, or the mean of the 3 largest."""
REDUCTIONS: tuple[str, ...] = get_args(Reduction)
NonNegFloat = Annotated[float, Field(ge=0)]
PositiveInt = Annotated[int, Field(gt=0)]
Slots = Annotated[list[int], Field(min_length=1)]


# -- the file ---------------------------------------------------------------------------------------
class GroupFile(StrictModel):
    """A threshold group (``fingertip``, ``palm``): regions binarised with one threshold."""

    threshold_counts: NonNegFloat
    """Default threshold [raw counts above baseline], used when a recording is not calibrated."""
    description: str = ""


class RegionFile(StrictModel):
    """A semantic region T1-T5 / P1-P4."""

    group: str
    slots: Slots
    """Vendor slots (``slot_base``-based, 1-based in the built-in files)."""
    reduction: Reduction = "max"
    description: str = ""


class AuxiliaryFile(StrictModel):
    """A named non-semantic taxel set (proximal finger rows, bend sensors); never part of contact."""

    kind: Literal["pressure", "bend"]
    slots: Slots
    description: str = ""


class CalibrationFile(StrictModel):
    """Parameters of `calibrate_thresholds` and `find_unloaded_stretch`."""

    k_sigma: NonNegFloat = 4.0
    margin_counts: NonNegFloat = 1.0
    floor_counts: NonNegFloat = 2.0
    window_frames: PositiveInt = 100
    search_frames: PositiveInt = 500


class LayoutFile(StrictModel):
    """A validated layout file; `load_layout` builds its runtime `TactileLayout`."""

    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    aliases: list[str] = []
    side: Literal["right", "left"]
    device: str
    description: str = ""
    num_slots: PositiveInt
    slot_base: Literal[0, 1] = 1
    full_scale_counts: PositiveInt = 255
    full_scale_newton: Annotated[float, Field(gt=0)]
    groups: Annotated[dict[str, GroupFile], Field(min_length=1)]
    regions: dict[str, RegionFile]
    auxiliary: dict[str, AuxiliaryFile] = {}
    calibration: CalibrationFile = CalibrationFile()


# -- the runtime object -----------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class TactileLayout:
    """A loaded layout. Region arrays are in `region_names` order (T1..T5, P1..P4)."""

    name: str
    aliases: tuple[str, ...]
    side: str
    device: str
    num_slots: int
    full_scale_newton: float
    full_scale_counts: int
    region_names: tuple[str, ...]
    region_groups: tuple[str, ...]
    """The threshold group of each region, e.g. ``("fingertip", ..., "palm")``."""
    reductions: tuple[str, ...]
    slot_index: Mapping[str, np.ndarray]
    """Region name -> 0-based taxel indices (into a ``(num_slots,)`` frame), read-only."""
    auxiliary_index: Mapping[str, np.ndarray]
    """Auxiliary set name -> 0-based taxel indices."""
    auxiliary_kinds: Mapping[str, str]
    group_thresholds: Mapping[str, float]
    """Group -> default threshold [counts above baseline] from the file."""
    calibration: CalibrationFile
    file: Path = Path("<memory>")
    _flat: np.ndarray = field(default=None, repr=False)  # (n,) the regions' taxel indices, end to end
    _starts: np.ndarray = field(default=None, repr=False)  # (R,) where each region starts in _flat
    _sizes: np.ndarray = field(default=None, repr=False)  # (R,) taxels per region

    @property
    def groups(self) -> tuple[str, ...]:
        return tuple(self.group_thresholds)

    @property
    def newton_per_count(self) -> float:
        return self.full_scale_newton / self.full_scale_counts

    def region_sizes(self) -> dict[str, int]:
        return {name: len(self.slot_index[name]) for name in self.region_names}

    def region_values(self, taxels: np.ndarray, baseline: np.ndarray | None = None) -> np.ndarray:
        """Reduce taxels to region values: ``(T, num_slots)`` or ``(num_slots,)`` -> ``(T, R)`` or ``(R,)``.

        ``baseline`` ``(num_slots,)`` [counts] is subtracted per taxel before the reduction. Returns float32
        [counts]. Vectorised: one gather of all region taxels, then one ``reduceat`` per reduction kind.
        """
        x = np.asarray(taxels)
        single = x.ndim == 1
        x = np.atleast_2d(x)
        if x.ndim != 2 or x.shape[1] != self.num_slots:
            raise ValueError(f"taxels must be (T, {self.num_slots}) or ({self.num_slots},), got {np.shape(taxels)}")
        sel = np.take(x, self._flat, axis=1).astype(np.float32)  # (T, n): every region's taxels, end to end
        if baseline is not None:
            sel -= np.asarray(baseline, np.float32)[self._flat]
        out = np.empty((x.shape[0], len(self.region_names)), np.float32)
        kinds = np.array(self.reductions)
        if "max" in self.reductions:
            rows = kinds == "max"
            out[:, rows] = np.maximum.reduceat(sel, self._starts, axis=1)[:, rows]
        if "sum" in self.reductions or "mean" in self.reductions:
            total = np.add.reduceat(sel, self._starts, axis=1)
            out[:, kinds == "sum"] = total[:, kinds == "sum"]
            out[:, kinds == "mean"] = (total / self._sizes)[:, kinds == "mean"]
        for r in np.flatnonzero(kinds == "top3mean"):  # mean of the (up to) 3 largest taxels
            seg = sel[:, self._starts[r] : self._starts[r] + self._sizes[r]]
            k = min(3, seg.shape[1])
            out[:, r] = -np.partition(-seg, k - 1, axis=1)[:, :k].mean(axis=1)
        return out[0] if single else out

    def auxiliary_values(self, name: str, taxels: np.ndarray) -> np.ndarray:
        """The raw taxels of one auxiliary set: ``(T, num_slots)`` -> ``(T, n)`` (e.g. the 5 bend sensors)."""
        if name not in self.auxiliary_index:
            raise UnknownNameError("auxiliary taxel set", name, list(self.auxiliary_index))
        return np.asarray(taxels)[..., self.auxiliary_index[name]]


def load_layout(path: Path | str) -> TactileLayout:
    """Read and validate a layout TOML file; every problem is a `ConfigError` naming file and field."""
    return parse_layout(read_toml(path, "layout file"), path)


def parse_layout(raw: dict, path: Path | str = "<memory>") -> TactileLayout:
    """Validate an already-parsed layout table and build the `TactileLayout`."""
    path = Path(str(path))
    spec = validate(LayoutFile, raw, path)
    raise_all([ConfigError(path.name, f, m) for f, m in _check(spec)])
    return _build(spec, path)


def _check(spec: LayoutFile) -> list[tuple[str, str]]:
    """Cross-field rules pydantic cannot express; returns ``(field, message)`` pairs."""
    problems: list[tuple[str, str]] = []
    expected = ", ".join(HUMAN_REGIONS)
    for name in spec.regions:
        if name not in HUMAN_REGIONS:
            problems.append((f"regions.{name}", f"unknown semantic region {name!r}; expected one of {expected} "
                             "(put other taxel sets under [auxiliary])"))
    missing = [r for r in HUMAN_REGIONS if r not in spec.regions]
    if missing:
        problems.append(("regions", f"missing semantic region(s) {', '.join(missing)}; a layout declares "
                         f"exactly {expected}"))
    for name, region in spec.regions.items():
        if region.group not in spec.groups:
            problems.append((f"regions.{name}.group", f"unknown group {region.group!r}; declared groups: "
                             f"{', '.join(spec.groups)}"))
    used = {r.group for r in spec.regions.values()}
    problems += [(f"groups.{g}", "no region uses this group") for g in spec.groups if g not in used]
    for name in spec.auxiliary:
        if name in HUMAN_REGIONS:
            problems.append((f"auxiliary.{name}", f"{name!r} is a semantic region; declare it under [regions]"))
    lo, hi = spec.slot_base, spec.slot_base + spec.num_slots - 1
    owner: dict[int, str] = {}
    sets = [(f"regions.{n}", r.slots) for n, r in spec.regions.items()]
    sets += [(f"auxiliary.{n}", a.slots) for n, a in spec.auxiliary.items()]
    for where, slots in sets:
        for i, slot in enumerate(slots):
            here = f"{where}.slots[{i}]"
            if not lo <= slot <= hi:
                based = "1-based, as in the vendor sheet" if spec.slot_base == 1 else "0-based"
                problems.append((here, f"slot {slot} is outside {lo}..{hi} (slots are {based})"))
            elif slot in owner:
                problems.append((here, f"slot {slot} is already in {owner[slot]}; a slot belongs to one set"))
            else:
                owner[slot] = here
    return problems


def _readonly(a) -> np.ndarray:
    a = np.asarray(a, np.intp)
    a.flags.writeable = False
    return a


def _build(spec: LayoutFile, path: Path) -> TactileLayout:
    names = HUMAN_REGIONS
    index = {n: _readonly([s - spec.slot_base for s in spec.regions[n].slots]) for n in names}
    sizes = np.array([len(index[n]) for n in names], np.intp)
    return TactileLayout(
        name=spec.name,
        aliases=tuple(spec.aliases),
        side=spec.side,
        device=spec.device,
        num_slots=spec.num_slots,
        full_scale_newton=spec.full_scale_newton,
        full_scale_counts=spec.full_scale_counts,
        region_names=names,
        region_groups=tuple(spec.regions[n].group for n in names),
        reductions=tuple(spec.regions[n].reduction for n in names),
        slot_index=MappingProxyType(index),
        auxiliary_index=MappingProxyType(
            {n: _readonly([s - spec.slot_base for s in a.slots]) for n, a in spec.auxiliary.items()}),
        auxiliary_kinds=MappingProxyType({n: a.kind for n, a in spec.auxiliary.items()}),
        group_thresholds=MappingProxyType({g: v.threshold_counts for g, v in spec.groups.items()}),
        calibration=spec.calibration,
        file=path.resolve() if path.name != "<memory>" else path,
        _flat=_readonly(np.concatenate([index[n] for n in names])),
        _starts=_readonly(np.concatenate([[0], np.cumsum(sizes)[:-1]])),
        _sizes=_readonly(sizes),
    )


# -- human binarisation -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Thresholds:
    """Contact thresholds for one recording [raw counts above baseline]: per group, optionally per region.

    A region is in contact when its value exceeds ``regions[name]`` if given, else ``groups[its group]``.
    ``baseline`` ``(num_slots,)`` [counts] is the per-taxel rest level (set by `calibrate_thresholds`).
    """

    groups: Mapping[str, float] = field(default_factory=dict)
    regions: Mapping[str, float] = field(default_factory=dict)
    baseline: np.ndarray | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "groups", MappingProxyType({k: float(v) for k, v in self.groups.items()}))
        object.__setattr__(self, "regions", MappingProxyType({k: float(v) for k, v in self.regions.items()}))
        if self.baseline is not None:
            object.__setattr__(self, "baseline", _frozen_float(self.baseline))

    @classmethod
    def defaults(cls, layout: TactileLayout) -> Thresholds:
        """The layout file's per-group defaults, zero baseline."""
        return cls(groups=dict(layout.group_thresholds))

    def per_region(self, layout: TactileLayout) -> np.ndarray:
        """``(R,)`` thresholds [counts] in ``layout.region_names`` order."""
        for name in self.regions:
            if name not in layout.region_names:
                raise UnknownNameError("tactile region", name, list(layout.region_names))
        for name in self.groups:
            if name not in layout.groups:
                raise UnknownNameError("threshold group", name, list(layout.groups))
        out = []
        for name, group in zip(layout.region_names, layout.region_groups):
            if name not in self.regions and group not in self.groups:
                raise T2RError(f"no threshold for region {name} (group {group!r}); give groups[{group!r}] "
                               f"or regions[{name!r}]")
            out.append(self.regions.get(name, self.groups.get(group)))
        return np.array(out, np.float32)


def _frozen_float(a) -> np.ndarray:
    a = np.array(a, np.float32)
    a.flags.writeable = False
    return a


def calibrate_thresholds(
    layout: TactileLayout,
    taxels_unloaded: np.ndarray,
    *,
    k_sigma: float | None = None,
    margin: float | None = None,
    floor: float | None = None,
) -> Thresholds:
    """Thresholds from an unloaded stretch ``(T, num_slots)`` of the recording itself.

    baseline = the per-taxel mean of the stretch. With ``v`` the baseline-subtracted region values of the
    stretch, ``threshold[group] = max(floor, max over the group's regions of (mean(v_r) + k_sigma * std(v_r))
    + margin)`` [counts]. Unset keywords come from the layout's ``[calibration]`` table.
    """
    cal = layout.calibration
    k = cal.k_sigma if k_sigma is None else k_sigma
    margin = cal.margin_counts if margin is None else margin
    floor = cal.floor_counts if floor is None else floor
    x = np.atleast_2d(np.asarray(taxels_unloaded))
    if x.shape[0] < 2:
        raise ValueError(f"an unloaded stretch needs at least 2 frames, got {x.shape[0]}")
    baseline = x.astype(np.float64).mean(axis=0)
    v = layout.region_values(x, baseline).astype(np.float64)
    noise = v.mean(axis=0) + k * v.std(axis=0)
    groups = {}
    for g in layout.groups:
        members = [r for r, grp in enumerate(layout.region_groups) if grp == g]
        groups[g] = max(floor, float(noise[members].max()) + margin)
    return Thresholds(groups=groups, baseline=baseline)


def binarize(
    layout: TactileLayout,
    taxels: np.ndarray,
    thresholds: Thresholds | None = None,
    baseline: np.ndarray | None = None,
) -> np.ndarray:
    """Human contact ``(T, R)`` bool [T1..T5, P1..P4]: region value above its threshold.

    Baseline: ``baseline`` if given, else ``thresholds.baseline``, else zero. ``thresholds`` None uses the
    layout's defaults.
    """
    thresholds = Thresholds.defaults(layout) if thresholds is None else thresholds
    base = baseline if baseline is not None else thresholds.baseline
    return layout.region_values(taxels, base) > thresholds.per_region(layout)


def find_unloaded_stretch(values: np.ndarray, *, window: int = 100, search: int | None = None) -> slice:
    """The quietest ``window`` frames among the first ``search`` (default ``5 * window``) of a recording.

    ``values`` ``(T, C)``: raw taxels or region values. Quiet = the smallest sum over channels of the window's
    mean plus its standard deviation (an unloaded glove reads low and flat); ties go to the earliest window.
    """
    x = np.asarray(values, np.float64)
    x = x[:, None] if x.ndim == 1 else x
    n = x.shape[0]
    if n < window:
        raise ValueError(f"the recording has {n} frames, fewer than the unloaded window of {window}")
    end = min(n, 5 * window if search is None else max(search, window))
    c1 = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x[:end], axis=0)])
    c2 = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x[:end] ** 2, axis=0)])
    mean = (c1[window:] - c1[:-window]) / window
    var = np.maximum((c2[window:] - c2[:-window]) / window - mean**2, 0.0)
    start = int(np.argmin((mean + np.sqrt(var)).sum(axis=1)))
    return slice(start, start + window)


def recording_thresholds(layout: TactileLayout, taxels: np.ndarray, unloaded: slice | None = None) -> Thresholds:
    """Calibrate from the recording's unloaded stretch: ``unloaded`` if given, else the quietest start window."""
    if unloaded is None:
        cal = layout.calibration
        unloaded = find_unloaded_stretch(taxels, window=cal.window_frames, search=cal.search_frames)
    return calibrate_thresholds(layout, np.asarray(taxels)[unloaded])
