"""The one error type of the study package.

A study file that cannot run (unknown parameter, bad distribution, too many points), a results
directory that belongs to another study, a cluster that cannot be reached: all are raised as
:class:`StudyError` with a one-line message naming what is wrong and what is allowed, so the CLI
catches one type and prints one line.
"""

from __future__ import annotations


class StudyError(ValueError):
    """A study that cannot be planned, checked, run or resumed; the message says why."""
