"""Reports a biomechanist reads: segment lengths (the paper's Table 1), cross-trial errors
(Table 2), per-trial errors (Figure 3), convergence, per-marker errors, bootstrap intervals and
warnings, recomputed from the files of an output folder (`write_report`); and the cross-trial
calibration that produces them (`run_cross`)."""

from .write import Report, write_report

__all__ = ["write_report", "Report"]
