"""Offline null-space analysis of logged stereo visual-servoing runs (the paper's section 2-4).

    from vslog_analysis import RunData, analyze, recompute, report_json
    run = RunData.from_log("runs/stacked_mono.mcap")   # or RunData.from_result(result)
    rec = recompute(run)          # per-step L_st, L_sm, L_3D, singular values, ranks, kernels, angles
    a = analyze(run)              # + agreement check, phase statistics, fits, depth, joint limits
    a.json == report_json(run)    # the report JSON (docs/report.md)
    analyze_many(runs)            # the same for many runs, one recomputation per group sharing a model

Importable without matplotlib, robosuite or the log reader; figures live in
:mod:`vslog_analysis.figures`, the Markdown/HTML report in :mod:`vslog_analysis.render`.
"""

from .agreement import RTOL_AGREE, Agreement, check_agreement
from .batched import Recomputed, recompute, secondary_velocity
from .fits import ExpFit, discrete_time_constant, fit_exponential
from .law_source import REBUILT_LAWS, LawSource, law_source
from .many import analyze_many, iter_analyze_many, recompute_many
from .rundata import RunData
from .summary import SCHEMA, RunAnalysis, analyze, analyze_recomputed, report_json

__all__ = ["REBUILT_LAWS", "RTOL_AGREE", "SCHEMA", "Agreement", "ExpFit", "LawSource", "Recomputed", "RunAnalysis",
           "RunData", "law_source",
           "analyze", "analyze_many", "analyze_recomputed", "check_agreement", "discrete_time_constant",
           "fit_exponential", "iter_analyze_many", "recompute", "recompute_many", "report_json", "secondary_velocity"]
