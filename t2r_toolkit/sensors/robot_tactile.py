"""The robot side of touch: TwinTac/FSR channels -> the hand's tactile regions, and human regions -> the hand's.

A hand file names, per tactile region, the real sensor channel that measures it (``twintac:0``, ``fsr:2``).
TwinTac channels are binarised against a baseline and per-channel thresholds from an unloaded calibration
recording; FSRs use a zero threshold in native units (as in the paper). `align_to_hand` maps the human
regions T1-T5/P1-P4 onto the hand's regions through each region's human pair, so metrics compare the shared
semantic regions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from t2r_toolkit.errors import ConfigError, T2RError
from t2r_toolkit.hands.spec import HUMAN_REGIONS
from t2r_toolkit.sensors.layout import _frozen_float

if TYPE_CHECKING:
    from t2r_toolkit.hands.spec import HandSpec


ROBOT_DRIVERS = ("fsr", "twintac")

TWINTAC_BASELINE_FRAMES = 50
"""The TwinTac reader's baseline: the mean of the first 50 unloaded frames."""


@dataclass(frozen=True)
class RobotTactileMap:
    """A hand's tactile regions, in the hand file's order, with their sensor channel and human pair."""

    region_names: tuple[str, ...]
    human: tuple[str, ...]
    """The paired human region (T1-T5, P1-P4) of each robot region."""
    drivers: tuple[str | None, ...]
    """``twintac``, ``fsr``, or None where the region has no real sensor."""
    channels: tuple[int | None, ...]
    file: str = "<memory>"

    @classmethod
    def from_hand(cls, hand: HandSpec) -> RobotTactileMap:
        file = hand.file.name
        drivers, channels = [], []
        for name, region in hand.tactile_regions.items():
            if region.sensor is None:
                drivers.append(None)
                channels.append(None)
                continue
            driver, _, channel = region.sensor.partition(":")
            if driver not in ROBOT_DRIVERS:
                raise ConfigError(file, f"tactile_regions.{name}.sensor",
                                  f"unknown sensor driver {driver!r}; expected one of: {', '.join(ROBOT_DRIVERS)}")
            drivers.append(driver)
            channels.append(int(channel))
        return cls(tuple(hand.tactile_regions), tuple(r.human for r in hand.tactile_regions.values()),
                   tuple(drivers), tuple(channels), file)

    @property
    def human_index(self) -> np.ndarray:
        """``(K,)`` index of each robot region's human pair into the T1..P4 order."""
        return np.array([HUMAN_REGIONS.index(h) for h in self.human], np.intp)


@dataclass(frozen=True, eq=False)
class RobotThresholds:
    """Real-robot contact thresholds, native units: TwinTac ``value - baseline > twintac``, FSR ``value > fsr``."""

    twintac: np.ndarray | None = None
    """``(N,)`` per-channel thresholds above baseline."""
    twintac_baseline: np.ndarray | None = None
    """``(N,)`` per-channel rest level."""
    fsr: float | np.ndarray = 0.0
    """Scalar or ``(M,)``; the paper uses zero."""

    def __post_init__(self) -> None:
        for name in ("twintac", "twintac_baseline"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _frozen_float(getattr(self, name)))


def twintac_baseline(channels: np.ndarray, frames: int = TWINTAC_BASELINE_FRAMES) -> np.ndarray:
    """``(N,)`` the mean of the first ``frames`` frames of a ``(T, N)`` TwinTac stream."""
    x = np.asarray(channels, np.float64)
    if x.ndim != 2 or x.shape[0] < 1:
        raise ValueError(f"TwinTac channels must be (T, N) with T >= 1, got {x.shape}")
    return x[:frames].mean(axis=0)


def calibrate_robot_thresholds(
    channels_unloaded: np.ndarray,
    *,
    baseline_frames: int = TWINTAC_BASELINE_FRAMES,
    k_sigma: float = 4.0,
    floor: float = 0.0,
    fsr: float = 0.0,
) -> RobotThresholds:
    """TwinTac thresholds from an unloaded calibration recording ``(T, N)`` [native units].

    baseline = mean of the first ``baseline_frames`` frames; with ``d = value - baseline`` over the whole
    recording, ``threshold[c] = max(floor, mean(d_c) + k_sigma * std(d_c))``. FSRs keep ``fsr`` (zero).
    """
    x = np.asarray(channels_unloaded, np.float64)
    base = twintac_baseline(x, baseline_frames)
    d = x - base
    return RobotThresholds(twintac=np.maximum(floor, d.mean(axis=0) + k_sigma * d.std(axis=0)),
                           twintac_baseline=base, fsr=fsr)


def robot_contacts(
    hand: HandSpec | RobotTactileMap,
    twintac: np.ndarray | None,
    fsr: np.ndarray | None,
    thresholds: RobotThresholds | None = None,
    *,
    baseline: np.ndarray | None = None,
) -> np.ndarray:
    """Real-robot contact ``(T, K)`` bool in the hand's region order, from ``twintac (T, N)`` and ``fsr (T, M)``.

    TwinTac: ``value - baseline > threshold`` (``baseline`` if given, else ``thresholds.twintac_baseline``);
    FSR: ``value > thresholds.fsr`` (zero when ``thresholds`` is None).
    """
    rmap = hand if isinstance(hand, RobotTactileMap) else RobotTactileMap.from_hand(hand)
    thresholds = RobotThresholds() if thresholds is None else thresholds
    streams = {d: None if x is None else np.asarray(x, np.float64) for d, x in (("twintac", twintac), ("fsr", fsr))}
    lengths = {x.shape[0] for x in streams.values() if x is not None}
    if len(lengths) > 1:
        raise ValueError(f"twintac and fsr have different frame counts: {sorted(lengths)}")
    for name, driver, ch in zip(rmap.region_names, rmap.drivers, rmap.channels):
        if driver is None:
            raise ConfigError(rmap.file, f"tactile_regions.{name}.sensor", "no real sensor declared; "
                              "robot_contacts needs one per region (twintac:N or fsr:N)")
        stream = streams[driver]
        if stream is None:
            raise ValueError(f"region {name!r} reads {driver}:{ch} but no {driver} stream was given")
        if stream.ndim != 2 or ch >= stream.shape[1]:
            raise ValueError(f"region {name!r} reads {driver}:{ch} but the {driver} stream has shape {stream.shape}, "
                             f"i.e. {stream.shape[1] if stream.ndim == 2 else 'no'} channels")
    limits = {}
    if "twintac" in rmap.drivers:
        base = baseline if baseline is not None else thresholds.twintac_baseline
        if base is None or thresholds.twintac is None:
            raise T2RError("TwinTac contact needs a baseline and per-channel thresholds; "
                           "use calibrate_robot_thresholds(unloaded_recording)")
        width = streams["twintac"].shape[1]
        if np.shape(base) != (width,) or np.shape(thresholds.twintac) != (width,):
            raise ValueError(f"the TwinTac stream has {width} channels but the baseline/thresholds have "
                             f"{np.shape(base)}/{np.shape(thresholds.twintac)}")
        streams["twintac"] = streams["twintac"] - np.asarray(base, np.float64)
        limits["twintac"] = np.asarray(thresholds.twintac, np.float64)
    if "fsr" in rmap.drivers:
        limits["fsr"] = np.broadcast_to(np.asarray(thresholds.fsr, np.float64), (streams["fsr"].shape[1],))
    out = np.zeros((lengths.pop() if lengths else 0, len(rmap.region_names)), bool)
    for k, (driver, ch) in enumerate(zip(rmap.drivers, rmap.channels)):
        out[:, k] = streams[driver][:, ch] > limits[driver][ch]
    return out


def align_to_hand(human_contacts: np.ndarray, hand: HandSpec | RobotTactileMap) -> np.ndarray:
    """Human contacts ``(T, 9)`` [T1..P4] -> ``(T, K)`` in the hand's region order, via each region's ``.human``.

    Human regions without a robot pair (T5 on LEAP) drop out, so metrics compare only the shared regions.
    """
    rmap = hand if isinstance(hand, RobotTactileMap) else RobotTactileMap.from_hand(hand)
    h = np.asarray(human_contacts)
    if h.shape[-1] != len(HUMAN_REGIONS):
        raise ValueError(f"human contacts must end in {len(HUMAN_REGIONS)} regions (T1..P4), got {h.shape}")
    return h[..., rmap.human_index]
