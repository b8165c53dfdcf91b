"""Scoring of tracker results (``sglafollow evaluate``, the end of ``sglafollow benchmark``).

One-pass evaluation (success / precision / normalised precision, :mod:`.ope`), result files (:mod:`.results_io`),
reports (:mod:`.report`) and plots (:mod:`.plots`). The benchmark runner that writes the results is
:mod:`sim_replay.benchmarking`; the dataset readers are :mod:`sim_replay.datasets`.
"""
from sim_replay.evaluation.ope import (CENTER_THRESHOLDS_PX, NORM_CENTER_THRESHOLDS, OVERLAP_THRESHOLDS,
                                       InvalidGTPolicy, Scores, average_scores, evaluate_sequence,
                                       failed_predictions)
from sim_replay.evaluation.report import EvaluationReport, default_policy, evaluate_results, format_tables
from sim_replay.evaluation.results_io import (ResultsError, SequenceResult, find_result_file, is_complete,
                                              load_sequence_result, write_sequence_results)

__all__ = ["CENTER_THRESHOLDS_PX", "NORM_CENTER_THRESHOLDS", "OVERLAP_THRESHOLDS", "EvaluationReport",
           "InvalidGTPolicy", "ResultsError", "Scores", "SequenceResult", "average_scores", "default_policy",
           "evaluate_results", "evaluate_sequence", "failed_predictions", "find_result_file", "format_tables",
           "is_complete", "load_sequence_result", "write_sequence_results"]
