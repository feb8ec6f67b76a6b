"""The teacher's N simulations on MuJoCo Warp (``EnvConfig.backend = "warp"``, the ``warp`` extra): the
`t2r_toolkit.teacher.physics.Physics` interface over one `mujoco_warp.Data` of N worlds.

    physics = WarpPhysics(models, object_qadr, object_vadr, config=WarpConfig(device="cuda"))

The env's arrays (``qpos``, ``qvel``, ``ctrl``, ``sensordata``, float64) are host mirrors: each call writes the
state to the device (float32, MuJoCo Warp's precision), runs there and reads back the rows of the worlds it
changed. `simulate` (the control step) runs every world at once: ``nstep`` times the hold of the guided worlds'
object (a Warp kernel) then `mujoco_warp.step`, captured once as a graph (a CUDA graph on a GPU; Warp captures on its CPU device too). A call for some worlds only
(`step` with a mask, `forward`: the resets) runs every world on the device and puts the others' state back.

What differs from C MuJoCo (`CPhysics`): float32 arithmetic; the scenes of different demonstrations are one model
with per-world (batched) fields, so they may differ only in fields MuJoCo Warp batches (sizes, poses, masses,
friction: what a task's seed changes); a world whose state turns non-finite is not reset (C MuJoCo resets it and
warns); both are counted by `unstable` and the env stops either way. Contact and constraint buffers are fixed
(``WarpConfig.nconmax``/``njmax`` per world): an overflow is an error, never a silently dropped contact.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.util
import logging

import mujoco
import numpy as np

from t2r_toolkit.teacher.physics import PhysicsError

log = logging.getLogger(__name__)

INSTALL = "pip install 't2r-toolkit[warp]' (mujoco-warp and warp-lang)"


def require_warp():
    """The ``warp`` module (mujoco_warp checked to be installed, imported where it is used), or a one-line
    `PhysicsError` saying how to install them."""
    missing = [name for name in ("warp", "mujoco_warp") if importlib.util.find_spec(name) is None]
    if missing:
        raise PhysicsError(f"--backend warp needs MuJoCo Warp ({', '.join(missing)} not installed): {INSTALL}")
    import warp

    warp.config.log_level = warp.LOG_WARNING  # not the banner and a line per module loaded
    return warp


def cuda_device(wp) -> str:
    """``cuda:0``, or a one-line `PhysicsError` where Warp sees no CUDA device."""
    wp.init()
    if wp.get_cuda_device_count() == 0:
        raise PhysicsError("--backend warp: Warp finds no CUDA device (no NVIDIA GPU or driver here); MuJoCo "
                           "Warp's CPU device compiles for minutes and steps about 100 worlds/s, for tests only "
                           "(env.warp.device = 'cpu'); use --backend mujoco on a CPU")
    return "cuda:0"


UNUSED_UNBATCHED = {"dof_length": "MuJoCo Warp reads it for sleeping only, which the teacher's scenes leave off"}
"""Fields MuJoCo Warp keeps one of for all worlds that may still differ between the scenes, and why that is safe."""


def _batched_fields(mjw, models: list[mujoco.MjModel]) -> list[str]:
    """The model fields MuJoCo Warp simulates with in which the worlds' scenes differ; a `PhysicsError` for one it
    cannot hold per world."""
    first = models[0]
    specs = {f.name: f.type for f in dataclasses.fields(mjw.Model)}
    unique = list({id(m): m for m in models}.values())
    out = []
    for name in sorted(specs):
        value = getattr(first, name, None)
        if not isinstance(value, np.ndarray) or all(np.array_equal(getattr(m, name), value) for m in unique[1:]):
            continue
        if tuple(getattr(specs[name], "shape", ()))[:1] == ("*",):
            out.append(name)
        elif name in UNUSED_UNBATCHED:
            log.debug("model field %s differs between the scenes, one kept: %s", name, UNUSED_UNBATCHED[name])
        else:
            raise PhysicsError(f"--backend warp: the demonstrations' scenes differ in model field {name!r}, which "
                               "MuJoCo Warp keeps one of for all worlds; train on demonstrations of one scene")
    return out


@functools.cache
def _build_kernels(wp):
    @wp.kernel
    def hold(guided: wp.array(dtype=wp.int32), held: wp.array2d(dtype=wp.float32),
             qadr: wp.array(dtype=wp.int32), vadr: wp.array(dtype=wp.int32),
             qpos: wp.array2d(dtype=wp.float32), qvel: wp.array2d(dtype=wp.float32)):
        w = wp.tid()
        if guided[w] == 0:
            return
        for i in range(qadr.shape[0]):
            qpos[w, qadr[i]] = held[w, i]
        for i in range(vadr.shape[0]):
            qvel[w, vadr[i]] = 0.0

    return hold


class WarpPhysics:
    """N worlds on MuJoCo Warp (see the module docstring); ``config``: a `WarpConfig`."""

    def __init__(self, models: list[mujoco.MjModel], object_qadr: np.ndarray, object_vadr: np.ndarray, *,
                 config=None):
        from t2r_toolkit.teacher.config import WarpConfig

        wp = require_warp()
        import mujoco_warp as mjw

        self.config = cfg = config or WarpConfig()
        self._wp, self._mjw = wp, mjw
        self.device = cuda_device(wp) if cfg.device == "cuda" else cfg.device
        self.num_worlds = N = len(models)
        m0 = models[0]
        fields = _batched_fields(mjw, models)
        with wp.ScopedDevice(self.device):
            try:
                self.model = mjw.put_model(m0, batch_sizes={name: N for name in fields})
            except (NotImplementedError, ValueError) as exc:
                raise PhysicsError(f"MuJoCo Warp cannot simulate the teacher's scene: {exc}") from None
            for name in fields:  # one row per world, from that world's scene
                array = getattr(self.model, name)
                host = array.numpy()
                rows = np.stack([np.asarray(getattr(m, name)) for m in models]).reshape(host.shape)
                array.assign(rows.astype(host.dtype))
            self.model.opt.warn_overflow = 0  # checked after each call, as an error
            self.data = mjw.make_data(m0, nworld=N, nconmax=cfg.nconmax, njmax=cfg.njmax)
            i32 = lambda a: wp.array(np.asarray(a, np.int32), dtype=wp.int32)
            self._qadr, self._vadr = i32(object_qadr), i32(object_vadr)
            self._guided = wp.zeros(N, dtype=wp.int32)
            self._held = wp.zeros((N, len(object_qadr)), dtype=wp.float32)
            self._mask = wp.zeros(N, dtype=wp.bool)
        self._hold_kernel = _build_kernels(wp)
        self._graphs: dict[int, object] = {}
        self.varying = fields
        """The model fields the worlds' scenes differ in (batched per world)."""
        self.qpos, self.qvel = np.zeros((N, m0.nq)), np.zeros((N, m0.nv))
        self.ctrl, self.sensordata = np.zeros((N, m0.nu)), np.zeros((N, m0.nsensordata))
        self._bad = np.zeros(N, np.int64)
        self._kept = ("qacc_warmstart", "act", "time")
        """Device state that is not mirrored: put back for the worlds a masked call must not change."""
        self._device_rows(np.arange(N))
        log.info("MuJoCo Warp %s on %s: %d worlds, %s", mjw.__version__, self.device, N,
                 f"batched fields {', '.join(fields)}" if fields else "one model")

    # -- host <-> device --------------------------------------------------------------------------------------
    def _upload(self) -> None:
        d = self.data
        for name in ("qpos", "qvel", "ctrl"):
            getattr(d, name).assign(getattr(self, name).astype(np.float32))

    def _device_rows(self, rows) -> None:
        """Read ``rows`` of the mirrored arrays back from the device; count the worlds that turned non-finite;
        stop on a buffer overflow."""
        d = self.data
        for name in ("qpos", "qvel", "ctrl", "sensordata"):
            getattr(self, name)[rows] = getattr(d, name).numpy()[rows]
        bad = ~(np.isfinite(self.qpos[rows]).all(axis=1) & np.isfinite(self.qvel[rows]).all(axis=1))
        self._bad[rows] += bad
        flags = self._overflow_flags()
        overflow = d.overflow.numpy()[rows] & flags
        if overflow.any():
            raise PhysicsError(f"MuJoCo Warp ran out of its {self._overflow_name(int(np.bitwise_or.reduce(overflow)))}"
                               f" in {int((overflow != 0).sum())} worlds: raise env.warp.nconmax (now "
                               f"{self.config.nconmax}) / env.warp.njmax (now {self.config.njmax})")

    def _overflow_flags(self) -> int:
        o = self._mjw.OverflowType
        return int(o.NEFC | o.BROADPHASE | o.NARROWPHASE | o.CCD | o.CONTACT_MATCH)

    def _overflow_name(self, bits: int) -> str:
        o = self._mjw.OverflowType
        return "constraint rows (njmax)" if bits & int(o.NEFC) else "contact slots (nconmax)"

    def _keep_others(self, mask: np.ndarray):
        """Save the unmirrored device state; the returned function puts it back for the worlds not in ``mask``."""
        d = self.data
        saved = {name: getattr(d, name).numpy().copy() for name in self._kept}

        def put_back() -> None:
            for name, old in saved.items():
                array = getattr(d, name)
                new = array.numpy().copy()
                new[~mask] = old[~mask]
                array.assign(new)
        return put_back

    # -- the interface ----------------------------------------------------------------------------------------
    def simulate(self, guided: np.ndarray, held: np.ndarray, nstep: int) -> None:
        """Every world ``nstep`` physics steps, the guided ones' object held on ``held`` (N, nq_obj) before each
        step and after the last."""
        wp = self._wp
        self._upload()
        self._guided.assign(guided.astype(np.int32))
        self._held.assign(np.asarray(held, np.float32))
        with wp.ScopedDevice(self.device):
            if self.config.graph and nstep not in self._graphs:
                with wp.ScopedCapture() as capture:  # compiles on the first call, as mujoco_warp's testspeed
                    self._substeps(nstep)
                self._graphs[nstep] = capture.graph  # None where Warp cannot capture (no CUDA mempool)
            graph = self._graphs.get(nstep)
            if graph is not None:
                wp.capture_launch(graph)
            else:
                self._substeps(nstep)
            self._hold()
        self._device_rows(slice(None))

    def _hold(self) -> None:
        d = self.data
        self._wp.launch(self._hold_kernel, dim=self.num_worlds,
                        inputs=[self._guided, self._held, self._qadr, self._vadr, d.qpos, d.qvel])

    def _substeps(self, nstep: int) -> None:
        for _ in range(nstep):
            self._hold()
            self._mjw.step(self.model, self.data)

    def step(self, mask: np.ndarray | None, nstep: int) -> None:
        every = mask is None or mask.all()
        put_back = None if every else self._keep_others(mask)
        self._upload()
        with self._wp.ScopedDevice(self.device):
            for _ in range(nstep):
                self._mjw.step(self.model, self.data)
        if put_back is not None:
            put_back()
        self._device_rows(slice(None) if every else np.flatnonzero(mask))

    def reset(self, ids: np.ndarray) -> None:
        mask = np.zeros(self.num_worlds, bool)
        mask[ids] = True
        self._upload()
        self._mask.assign(mask)
        with self._wp.ScopedDevice(self.device):
            self._mjw.reset_data(self.model, self.data, reset=self._mask)
        self._bad[ids] = 0
        self._device_rows(ids)

    def forward(self, ids: np.ndarray) -> None:
        mask = np.zeros(self.num_worlds, bool)
        mask[ids] = True
        put_back = self._keep_others(mask)
        self._upload()
        with self._wp.ScopedDevice(self.device):
            self._mjw.forward(self.model, self.data)
        put_back()
        self._device_rows(ids)

    def unstable(self) -> np.ndarray:
        """(N,) steps after which a world's state was not finite, since its last reset."""
        return self._bad.copy()
