"""The one error type of the bag package.

Everything that can go wrong with a bag the caller asked for (a path that is not a bag, a
topic that was not declared, a file that cannot be repaired, ...) is raised as
:class:`BagError`, so callers (the recorder node, the CLI) need to catch exactly one type.
Errors of rosbags and mcap are wrapped, with the original chained as ``__cause__``.
"""

from __future__ import annotations


class BagError(Exception):
    """A bag could not be written, read, inspected or repaired; the message says why."""


class McapFormatError(BagError):
    """A record of an MCAP file does not have the layout the specification gives it.

    Raised by the record-level code (:mod:`.mcapfile`) and caught where a damaged record is
    an expected finding (verification, repair) rather than an error.
    """


class BagArgumentError(BagError, ValueError):
    """An argument the bag API does not take (a compression, chunk size, metadata name, ...).

    A ``ValueError`` too, as Python's convention for a bad argument has it; the message names
    the argument and what is allowed.
    """
