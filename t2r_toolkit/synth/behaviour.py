"""The person's own ways of touching, drawn per demonstration: contacts the hand's geometry cannot predict.

    plan = TouchPlan.draw(style, cfg, rng, palm_rest=script.palm_rest)   # cfg: `SynthConfig.touch.behaviour`
    plan.as_metadata()                                                   # the demonstration's human_touch.behaviour

- **side contacts**: a grasping finger touches with the side of its phalanx instead of the pad (the glove reads the
  contact turned round the finger by ``side_roll_deg``: `GloveReader.side_contacts`); the fingertip is just as close
  to the object, so a proximity rule still calls it a contact, while the glove feels little or nothing;
- **a resting finger**: the finger next to the grasping ones curls with the grasp and rests a few millimetres from
  the object without touching it (`RestingFinger`, run by the `Demonstrator`): close enough for a proximity rule
  (and the object-aware reference) to put it on the object;
- **palm rest**: after letting go, the person lays the heel of the hand on the object for a moment
  (`Demonstrator.palm_rest`): a palm contact, which no fingertip proximity rule predicts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import mujoco
import numpy as np

from t2r_toolkit.synth.config import TouchBehaviourConfig
from t2r_toolkit.synth.human import FINGERS, JOINT_NAMES, GraspStyle, posture

CURL = MappingProxyType({f: posture({f"{f}_mcp_abd": 0.05, f"{f}_mcp_flex": 1.0, f"{f}_pip": 1.1})
                         for f in FINGERS[1:]})
"""[rad] where a resting finger curls towards (it stops at its gap long before)."""
CURL_SPEED = 1.0
"""[1/s] fraction of the way to `CURL` per second (a resting finger drifts, it does not grasp)."""


@dataclass(frozen=True)
class TouchPlan:
    """What the person does differently from the scripted style in one demonstration."""

    side_roll_deg: Mapping[str, float] = field(default_factory=dict)
    """Grasping finger -> how far round its phalanx the person touches [deg] (signed: towards the thumb or away)."""
    resting_finger: str | None = None
    resting_gap_m: float = 0.0
    palm_rest: bool = False
    palm_force_n: float = 1.0
    """[N] the palm's push that ends its descent."""
    palm_seconds: float = 0.5
    """[s] how long the palm rests on the object."""

    @classmethod
    def draw(cls, style: GraspStyle, cfg: TouchBehaviourConfig | None, rng: np.random.Generator, *,
             palm_rest: bool) -> TouchPlan:
        """The choices of one demonstration (``cfg`` None: none); ``palm_rest``: whether the script has one."""
        if cfg is None:
            return cls()
        roll = {}
        for f in style.fingers:
            side = rng.random() < cfg.side_contact_probability
            angle = rng.uniform(*cfg.side_roll_deg) * rng.choice([-1.0, 1.0])
            if side:
                roll[f] = round(float(angle), 2)
        free = [f for f in FINGERS[1:] if f not in style.fingers]
        neighbour = next((f for f in free if FINGERS.index(f) == max(FINGERS.index(g) for g in style.fingers) + 1),
                         None)
        rest = rng.random() < cfg.resting_finger_probability
        gap = float(rng.uniform(*cfg.resting_gap_m))
        palm = rng.random() < cfg.palm_rest_probability
        return cls(MappingProxyType(roll), neighbour if rest and not style.palm else None, gap if rest else 0.0,
                   bool(palm and palm_rest), cfg.palm_rest_force_n, cfg.palm_rest_s)

    def rolls_rad(self) -> np.ndarray:
        """(5,) [rad] thumb..little, for `GloveReader.side_roll`."""
        return np.deg2rad([self.side_roll_deg.get(f, 0.0) for f in FINGERS])

    def as_metadata(self) -> dict:
        return {"side_contact_deg": dict(self.side_roll_deg), "resting_finger": self.resting_finger,
                "resting_gap_mm": round(1000 * self.resting_gap_m, 2), "palm_rest": self.palm_rest}


class RestingFinger:
    """Keeps one non-grasping finger curled towards the object at a gap [m], never touching it: each control step
    it curls on while its phalanges are farther than the gap from the object, and uncurls when closer than 70 % of
    it or touching."""

    def __init__(self, model: mujoco.MjModel, hand, finger: str, gap: float, object_body: int):
        self.model, self.finger, self.gap = model, finger, gap
        self.joints = np.array([JOINT_NAMES.index(n) for n in JOINT_NAMES if n.startswith(f"{finger}_")])
        bodies = {int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{hand.prefix}{finger}_{seg}"))
                  for seg in ("middle", "distal")}
        collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
        self.finger_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies and collides[g]]
        self.object_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == object_body and collides[g]]
        self.beta = 0.0
        self.closest = np.inf
        """[m] the closest the finger came to the object while resting."""
        self.touched = False
        self._fromto = np.zeros(6)

    def distance(self, data: mujoco.MjData) -> float:
        """[m] from the finger's middle and distal phalanges to the object (0.05 when farther)."""
        best = 0.05
        for a in self.finger_geoms:
            for b in self.object_geoms:
                best = min(best, mujoco.mj_geomDistance(self.model, data, a, b, 0.05, self._fromto))
        return best

    def update(self, q: np.ndarray, data: mujoco.MjData, touching: bool, dt: float) -> np.ndarray:
        """The joint targets ``q`` (20,) with this finger's replaced by its resting curl."""
        d = self.distance(data)
        self.closest = min(self.closest, d)
        self.touched |= touching
        if touching or d < 0.7 * self.gap:
            self.beta = max(0.0, self.beta - CURL_SPEED * dt)
        elif d > self.gap:
            self.beta = min(1.0, self.beta + CURL_SPEED * dt)
        out = np.array(q, float)
        j = self.joints
        out[j] = q[j] + self.beta * (CURL[self.finger][j] - q[j])
        return out

    def summary(self) -> dict:
        return {"closest_mm": round(1000 * float(self.closest), 2) if np.isfinite(self.closest) else None,
                "touched": bool(self.touched), "curl": round(float(self.beta), 3)}
