"""The input of the offline analysis: one run's step arrays, metadata, frames and events.

A :class:`RunData` comes either from an MCAP log (:meth:`RunData.from_log`, through
``vslog.log.read_run``) or from a run still in memory (:meth:`RunData.from_result`, from
``vslog_sim.experiment.RunResult``). Both give the arrays of :func:`vslog.step.steps_to_arrays`.

Everything the analysis needs to *recompute* the model is validated here, once, so that a log
the analysis cannot interpret fails with one clear :class:`vslog.errors.BadInput` line.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vslog.errors import BadInput
from vslog.model import Rig, StereoRig
from vslog.step import steps_to_arrays

KNOWN_INTERACTION = ("desired", "current", "mean")
KNOWN_DEPTH = ("estimated", "true", "desired")  # or a constant depth in metres (a number > 0)

#: Step arrays without which nothing can be recomputed.
REQUIRED_ARRAYS = ("iteration", "sim_time", "phase", "valid", "s")


@dataclass
class RunData:
    """One run, as the analysis sees it.

    ``arrays``: the names and shapes of :func:`vslog.step.steps_to_arrays` (``s`` (n, 4),
    ``v_cmd`` (n, 6) in ``F_e``, ``L`` (n, 4, 6), ``W`` (n, m, 6), ...). ``frames``: world poses
    ``world_T_<name>`` as (n, 4, 4) arrays keyed by frame name ("e", "l", "r", "object", ...).
    ``events``: ``(sim_time, level, message)``. ``truncated``: the log ends without its summary
    (a crashed or killed run): the analysis reports what is there and says so.
    ``q_limits``: (n_joints, 2) lower/upper joint limits in radians, when known.
    """

    arrays: dict[str, np.ndarray]
    metadata: dict[str, Any]
    law: str
    truncated: bool = False
    frames: Mapping[str, np.ndarray] = field(default_factory=dict)
    events: list[tuple[float, str, str]] = field(default_factory=list)
    source: str = "<memory>"
    q_limits: np.ndarray | None = None
    stopped_reason: str | None = None
    completeness: str = "complete"  # "complete" | "truncated" | "stopped_early" (vslog.log.RunLog)

    # -- construction ----------------------------------------------------------------------
    @classmethod
    def from_log(cls, path: str | Path) -> RunData:
        """Read an MCAP run log with ``vslog.log.read_run``; unreadable input is ``BadInput``."""
        path = Path(path)
        if path.is_dir():
            raise BadInput(f"{path}: is a directory, not a run log")
        if not path.exists():
            raise BadInput(f"{path}: no such file")
        try:
            from vslog.log import LogError, read_run
        except ImportError as exc:  # the reader is part of vslog; a broken install is bad input too
            raise BadInput(f"{path}: cannot import the log reader vslog.log.read_run ({exc})") from None
        try:
            log = read_run(path)
        except (LogError, BadInput) as exc:
            msg = str(exc)  # the reader's messages already name the file
            raise BadInput(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
        except OSError as exc:
            raise BadInput(f"{path}: {exc.strerror or exc}") from None
        meta = dict(getattr(log, "metadata", None) or {})
        return cls(arrays=dict(log.arrays), metadata=meta, law=str(getattr(log, "law", meta.get("law", ""))),
                   truncated=bool(getattr(log, "truncated", False)), frames=_LazyFrames(log),
                   events=[tuple(e) for e in (getattr(log, "events", None) or [])], source=str(path),
                   q_limits=_q_limits_from_metadata(meta), stopped_reason=log.stopped_reason,
                   completeness=log.completeness).validated()

    @classmethod
    def from_result(cls, result) -> RunData:
        """A run still in memory (``vslog_sim.experiment.RunResult``): no log file involved."""
        memory = result.memory
        if not memory.steps:
            raise BadInput("the run has no steps")
        frames: dict[str, np.ndarray] = {}
        obs = memory.observations
        if obs:
            # only frames present at every step can be stacked
            names = set(obs[0].world_T)
            for o in obs[1:]:
                names &= set(o.world_T)
            frames = {name: np.stack([np.asarray(o.world_T[name], dtype=float) for o in obs]) for name in sorted(names)}
        q_limits = next((np.asarray(o.q_limits, dtype=float) for o in obs if o.q_limits is not None), None)
        meta = dict(memory.metadata)
        return cls(arrays=steps_to_arrays(memory.steps), metadata=meta, law=str(meta.get("law", "")),
                   truncated=False, frames=frames,
                   events=[(e.sim_time, e.level, e.message) for e in memory.events],
                   source="<memory>", q_limits=q_limits if q_limits is not None else _q_limits_from_metadata(meta),
                   stopped_reason=result.stopped_reason,
                   completeness="complete" if result.stopped_reason is None else "stopped_early").validated()

    # -- validation --------------------------------------------------------------------------
    def validated(self) -> RunData:
        """Check that the run can be analysed; raise ``BadInput`` (one line) otherwise."""
        self._check_steps()
        self._check_law()
        per = self._check_rig()
        self._check_config(per)
        p = self.arrays.get("p_e_true")
        if p is not None and p.ndim == 2 and p.shape[1] not in (0, 3 * self.n_points):
            raise BadInput(f"{self.source}: p_e_true must hold 3 values per point ({3 * self.n_points}), "
                           f"got {p.shape[1]}")
        return self

    def _check_steps(self) -> None:
        """The step arrays: the required ones, at least one step, as many rows each, features in ``s``."""
        where = self.source
        missing = [k for k in REQUIRED_ARRAYS if k not in self.arrays]
        if missing:
            raise BadInput(f"{where}: the log has no servo steps with {', '.join(missing)} "
                           "(missing /servo/step topic?)")
        n = self.n_steps
        if n == 0:
            raise BadInput(f"{where}: the log holds no servo steps")
        for k, a in self.arrays.items():
            if len(a) != n:
                raise BadInput(f"{where}: step array {k!r} has {len(a)} rows, expected {n}")
        s = self.arrays["s"]
        if s.ndim != 2 or s.shape[1] == 0:
            raise BadInput(f"{where}: s must hold the features of at least one point, got s of shape {s.shape[1:]}")

    def _check_law(self) -> None:
        """The run names its law (the steps' or the run metadata's), the same in both."""
        if not self.law:
            self.law = str(self.metadata.get("law", ""))
        meta_law = str(self.metadata.get("law", self.law))
        if not self.law:
            raise BadInput(f"{self.source}: the log does not name its law")
        if meta_law != self.law:
            raise BadInput(f"{self.source}: the steps say law {self.law!r}, the run metadata {meta_law!r}")

    def _check_rig(self) -> int:
        """The run metadata holds a nominal rig the analysis knows, and ``s`` a whole number of
        its points; its features per point returned."""
        where = self.source
        if not self.metadata:
            raise BadInput(f"{where}: the log has no run metadata (vslog.run record): calibration unknown")
        for key in ("nominal_rig", "config"):
            if not isinstance(self.metadata.get(key), dict):
                raise BadInput(f"{where}: run metadata has no {key!r}: the analysis needs the nominal calibration")
        try:
            rig = self.nominal_rig
        except (KeyError, TypeError, ValueError) as exc:
            raise BadInput(f"{where}: nominal_rig in the run metadata is not a calibration the analysis knows "
                           f"({exc})") from None
        per = rig.features_per_point
        s = self.arrays["s"]
        if s.shape[1] % per:
            what = "4 features per point" if per == 4 else f"{per} features per point (2 per camera)"
            raise BadInput(f"{where}: s must hold {what}, got s of shape {s.shape[1:]}")
        return per

    def _check_config(self, per: int) -> None:
        """The config's interaction and depth are ones the analysis knows, its gains and period
        numbers (a recording may leave the gains out), its ``s_star`` as many features as ``s``
        (``per`` a point)."""
        where, cfg, s = self.source, self.config, self.arrays["s"]
        for key, known in (("interaction", KNOWN_INTERACTION), ("depth", KNOWN_DEPTH)):
            value = cfg.get(key, known[0])
            constant = key == "depth" and isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0
            if value not in known and not constant:
                raise BadInput(f"{where}: config {key}={value!r} is not one the analysis knows ({', '.join(known)}"
                               + (" or a depth in metres)" if key == "depth" else ")"))
        for key in ("lambda", "gamma", "dt"):
            if self.imported and key != "dt" and cfg.get(key) is None:
                continue  # a recording need not say its gains: the numbers that need them are "not available"
            try:
                ok = np.isfinite(float(cfg[key]))
            except (KeyError, TypeError, ValueError):
                ok = False
            if not ok:
                raise BadInput(f"{where}: run metadata config has no valid {key!r}")
        star = np.asarray(cfg.get("s_star", ()), dtype=float)
        if star.shape != (s.shape[1],):
            raise BadInput(f"{where}: config s_star must hold {s.shape[1]} features ({per} per point, as s), "
                           f"got {star.tolist()}")

    @property
    def n_points(self) -> int:
        """k: the number of points (markers) the run servoed on."""
        return int(self.arrays["s"].shape[1] // self.nominal_rig.features_per_point)

    @property
    def n_cameras(self) -> int:
        """N: the cameras of the (nominal) rig."""
        return self.nominal_rig.n_cameras

    def point_view(self, i: int = 0) -> RunData:
        """This run as if it had servoed on point ``i`` alone: ``s``, ``s_star`` and
        ``p_e_true`` (arrays and config) cut to that point; everything else shared. The
        one-point analysis of the paper (section 2.3) runs on it."""
        a = dict(self.arrays)
        per = self.nominal_rig.features_per_point
        a["s"] = self.arrays["s"][:, per * i:per * i + per]
        if "s_star" in a:
            a["s_star"] = self.arrays["s_star"][:, per * i:per * i + per]
        if "p_e_true" in a and a["p_e_true"].shape[1]:
            a["p_e_true"] = self.arrays["p_e_true"][:, 3 * i:3 * i + 3]
        meta = {**self.metadata, "config": {**self.config, "s_star": list(self.s_star[per * i:per * i + per])}}
        return RunData(arrays=a, metadata=meta, law=self.law, truncated=self.truncated, frames=self.frames,
                       events=self.events, source=self.source, q_limits=self.q_limits,
                       stopped_reason=self.stopped_reason)

    # -- views -------------------------------------------------------------------------------
    @property
    def n_steps(self) -> int:
        return int(len(self.arrays["iteration"]))

    @property
    def config(self) -> dict:
        return self.metadata.get("config", {})

    @property
    def nominal_rig(self) -> Rig:
        """The calibration the controller believed (and the analysis recomputes with): a
        ``StereoRig`` for the paper's rig, a ``Rig`` of 1-4 cameras otherwise."""
        return rig_from_dict(self.metadata["nominal_rig"])

    @property
    def stereo_rig(self) -> StereoRig:
        """The nominal rig of a run on the paper's stereo rig (what the stereo fast path and the
        k-point analysis work with); BadInput for another rig."""
        rig = self.nominal_rig
        if not isinstance(rig, StereoRig):
            raise BadInput(f"{self.source}: the rig has {rig.n_cameras} camera(s), not the stereo pair this "
                           "analysis is for (vslog_analysis.rigs recomputes runs on any rig)")
        return rig

    @property
    def true_rig(self) -> Rig | None:
        d = self.metadata.get("true_rig")
        return Rig.from_dict(d) if isinstance(d, dict) else None

    @property
    def calibration(self) -> str:
        """The scenario name ("ideal", "rough", a user file's name)."""
        sc = self.metadata.get("scenario", {})
        return str(sc.get("name", "unknown")) if isinstance(sc, dict) else str(sc)

    @property
    def backend(self) -> str:
        """The simulator's name ("kinematic", "robosuite", ...)."""
        b = self.metadata.get("backend")
        if isinstance(b, dict):
            return str(b.get("name", "unknown"))
        return str(b) if b else "unknown"

    @property
    def dt(self) -> float:
        return float(self.config["dt"])

    @property
    def lam(self) -> float:
        """The gain lambda (NaN: an imported recording that does not give it)."""
        x = self.config.get("lambda")
        return float("nan") if x is None else float(x)

    @property
    def gamma(self) -> float:
        x = self.config.get("gamma")
        return float("nan") if x is None else float(x)

    @property
    def controller_recorded(self) -> bool:
        """Whether the log says its commands came from vslog's controller of its law (the
        ``controller`` record of vslog's experiment loop, or a ``vslog import``, which evaluates
        the law at the recorded features); a loop of the user's own, logged with ``McapSink``,
        has none."""
        c = self.metadata.get("controller")
        return self.imported or (isinstance(c, dict) and c.get("law") == self.law)

    @property
    def imported(self) -> bool:
        """A run imported from a recording (``vslog import``): its command is data, not the
        simulator's law, and it has no ground truth (true depth, true pose)."""
        return isinstance(self.metadata.get("imported"), dict)

    @property
    def replay(self) -> bool:
        """An open-loop replay (``vslog replay``): the features are the source run's, not the
        result of this law's commands."""
        return isinstance(self.metadata.get("replay"), dict)

    @property
    def has_ground_truth(self) -> bool:
        """Whether the log holds the true object point (``p_e_true``) at some step."""
        p = self.arrays.get("p_e_true")
        return p is not None and np.size(p) > 0 and bool(np.isfinite(np.asarray(p, dtype=float)).all(-1).any())

    @property
    def s_star(self) -> np.ndarray:
        return np.asarray(self.config["s_star"], dtype=float)

    @property
    def positioning_steps(self) -> int:
        return int(self.config.get("positioning_steps", int(np.sum(self.arrays["phase"] == 1))))

    @property
    def label(self) -> str:
        """A short name for headings: ``<file stem> (<law>)``."""
        stem = Path(self.source).stem if self.source != "<memory>" else "run"
        return self.law if stem == self.law else f"{stem} ({self.law})"


def rig_from_dict(d: Any) -> Rig:
    """``Rig.from_dict(d)``, made (and validated) once per distinct content of ``d``: the
    runs of a sweep share their nominal rig, and a rig is immutable. Keyed by the dict's JSON
    text, which tells every float apart (``-0.0`` from ``0.0``); a dict JSON cannot write
    (numpy arrays in it) is converted every time."""
    try:
        key = json.dumps(d)
    except (TypeError, ValueError):
        return Rig.from_dict(d)
    return _rig_of_json(key)


@functools.lru_cache(maxsize=256)
def _rig_of_json(key: str) -> Rig:
    return Rig.from_dict(json.loads(key))


class _LazyFrames(Mapping):
    """``RunLog.frames`` resolved on first use: resolving /tf for every step of a long log costs
    seconds, and the report's numbers do not need it."""

    def __init__(self, log) -> None:
        self._log = log
        self._frames: dict[str, np.ndarray] | None = None

    def _get(self) -> dict[str, np.ndarray]:
        if self._frames is None:
            self._frames = dict(getattr(self._log, "frames", None) or {})
        return self._frames

    def __getitem__(self, key: str) -> np.ndarray:
        return self._get()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())


def _q_limits_from_metadata(meta: dict) -> np.ndarray | None:
    """Joint limits (n, 2), radians, when the backend recorded them in the run metadata."""
    for holder in (meta.get("backend"), meta.get("robot"), meta):
        if isinstance(holder, dict):
            for key in ("q_limits", "joint_limits_rad", "joint_limits"):
                if key in holder:
                    try:
                        lim = np.asarray(holder[key], dtype=float)
                    except (TypeError, ValueError):
                        continue
                    if lim.ndim == 2 and lim.shape[1] == 2:
                        return lim
    return None
