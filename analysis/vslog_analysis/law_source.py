"""Where the analysis gets a run's law from: its own rebuild, the law's own methods, or the log.

* ``rebuilt``: the paper's two laws (:data:`REBUILT_LAWS`) are rebuilt here from the paper's
  equations with the ``vslog.model`` primitives, never with ``vslog.control``: comparing that
  rebuild with what the controller logged checks the controller.
* ``law``: any other law (a plug-in, :mod:`vslog.control.registry`) is imported again from the
  log's ``law_plugin`` record, its source file's hash checked against the logged one, and the
  analysis calls the law's own ``compute_jacobian`` and ``compute_error_map`` at the analysis's
  evaluation points; the agreement check then checks the loop's arithmetic (eq. 10-11, the
  projection, the logging), not the law's model.
* ``logged``: a law that cannot be imported again (no ``law_plugin`` record, the module is not
  there, its source changed since the run): the analysis takes the logged ``L``, ``W`` and
  ``e1`` as they are, recomputes the command, the ranks and the kernels from them, and says so.

Only the ``law`` source imports ``vslog.control`` (lazily, here): a plug-in law is a
``vslog.control.ServoLaw`` subclass, and nothing else can evaluate it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .rundata import RunData

#: The laws whose ``W`` and ``e1`` the analysis rebuilds (section 3; ``ibvs`` on the rig path,
#: :mod:`vslog_analysis.rigs`).
REBUILT_LAWS = ("real_stereo", "stacked_mono", "ibvs")
MODES = ("rebuilt", "law", "logged")


@dataclass(frozen=True)
class LawSource:
    """How the analysis evaluates one run's law; ``detail`` says it in one sentence (the report's
    ``law_source.detail``); ``law`` is the law instance of the ``law`` mode."""

    name: str
    mode: str
    detail: str
    plugin: dict | None = None
    law: Any = None

    def to_json(self) -> dict:
        out: dict[str, Any] = {"mode": self.mode, "detail": self.detail}
        if self.plugin is not None:
            out.update({k: self.plugin.get(k) for k in ("spec", "kind", "class", "source", "sha256")})
        return out

    def blocks(self, s: np.ndarray, p: np.ndarray, L3st: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(L, W, E)`` of the law (mode ``law``) at features ``s`` (N, k, 4) with points ``p``
        (N, k, 3) and blocks ``L_3D^st`` (N, k, 4, 3): (N, 4k, 6), (N, m, 6), (N, m, 4k), one call
        of each method per row (the contract is per step)."""
        law = self.law
        N = s.shape[0]
        L_rows, W_rows, E_rows = [], [], []
        for i in range(N):
            L, W = law.compute_jacobian(s[i], p[i])
            L_rows.append(np.asarray(L, dtype=float))
            W_rows.append(np.asarray(W, dtype=float))
            E_rows.append(np.asarray(law.compute_error_map(L3st[i]), dtype=float))
        k = s.shape[1]
        if not N:
            return np.zeros((0, 4 * k, 6)), np.zeros((0, 0, 6)), np.zeros((0, 0, 4 * k))
        return np.stack(L_rows), np.stack(W_rows), np.stack(E_rows)


def law_source(run: RunData) -> LawSource:
    """The :class:`LawSource` of ``run`` (see the module docstring)."""
    plugin = run.metadata.get("law_plugin")
    if run.law in REBUILT_LAWS and not isinstance(plugin, dict):
        return LawSource(run.law, "rebuilt", "the analysis rebuilds the law from the paper's equations, "
                                             "independently of the controller")
    if not isinstance(plugin, dict) or not isinstance(plugin.get("spec"), str):
        return LawSource(run.law, "logged", f"the log does not say how to import law {run.law!r} (no law_plugin "
                                            "record): L, W and e1 are the logged ones, not recomputed")
    why = _importable(run, plugin)
    if isinstance(why, str):
        return LawSource(run.law, "logged", f"{why}: L, W and e1 are the logged ones, not recomputed", plugin)
    return LawSource(run.law, "law", f"the law's own compute_jacobian and compute_error_map, imported again from "
                                     f"{plugin['spec']} (source hash as logged)", plugin, why)


def _importable(run: RunData, plugin: dict):
    """The law instance, or why there is none (a sentence)."""
    from vslog.control.registry import make_law, resolve_law  # a plug-in is a vslog.control.ServoLaw

    spec = plugin["spec"]
    try:
        ref = resolve_law(spec)
    except Exception as exc:  # noqa: BLE001 - whatever stops the import is the reason
        return f"law {run.law!r} cannot be imported again ({exc})"
    logged = plugin.get("sha256")
    if logged and ref.sha256 != logged:
        return (f"the source of law {run.law!r} ({ref.source}) changed since the run (sha256 {str(ref.sha256)[:12]}, "
                f"logged {str(logged)[:12]})")
    if ref.name != run.law:
        return f"{spec} is now law {ref.name!r}, the log's is {run.law!r}"
    cfg = run.config
    try:
        return make_law(ref, run.nominal_rig, run.s_star,
                        interaction=str(cfg.get("interaction", "desired")), depth=str(cfg.get("depth", "estimated")))
    except Exception as exc:  # noqa: BLE001
        return f"law {run.law!r} cannot be made again ({exc})"
