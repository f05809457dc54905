"""Plug-in laws that break the law contract, each in its own way (tests/test_laws.py names them
as ``tests.plugin_laws:CLASS``)."""

from __future__ import annotations

import dataclasses

import numpy as np

from vslog.control import StackedMonoLaw


class WrongShapeLaw(StackedMonoLaw):
    """W with five columns."""

    name = "wrong_shape"

    def compute_jacobian(self, s, p):
        L, W = super().compute_jacobian(s, p)
        return L, W[:, :5]


class AwayFromGoalLaw(StackedMonoLaw):
    """Fine at s*, raises anywhere else (with interaction='current': at the first step)."""

    name = "away_from_goal"

    def compute_jacobian(self, s, p):
        if not np.allclose(np.asarray(s).reshape(-1), self.s_star):
            raise RuntimeError("only knows the goal")
        return super().compute_jacobian(s, p)


class TiredLaw(StackedMonoLaw):
    """Raises at its 40th evaluation (with interaction='current': mid-run)."""

    name = "tired"
    calls = 0

    def compute_jacobian(self, s, p):
        type(self).calls += 1
        if type(self).calls > 40:
            raise ArithmeticError("tired of servoing")
        return super().compute_jacobian(s, p)


class DivergingLaw(StackedMonoLaw):
    """Its twist is ``bad`` (NaN or infinite) from its 11th command on."""

    name = "diverging"
    calls = 0
    bad = float("nan")

    def command(self, s, v_sec=None, p_e_true=None):
        cmd = super().command(s, v_sec, p_e_true)
        type(self).calls += 1
        return cmd if type(self).calls <= 10 else dataclasses.replace(cmd, v=np.full(6, self.bad))


class NotALaw:
    name = "not_a_law"
