"""Where the parts of a rosbag2 bag are, and whether they are complete.

A bag written by :class:`~scan_nodes.bag.writer.BagWriter` is a directory ``NAME/`` holding
``NAME.mcap`` and ``metadata.yaml``.  ``metadata.yaml`` is written last, after the MCAP file
has been closed with its summary and footer; a recorder killed before that leaves a bag
without ``metadata.yaml`` and with an MCAP file that ends mid-record.  This module tells
those cases apart without reading the messages, and also finds the two kinds of damage that
no kill leaves: a file that is not MCAP at all (refused with :class:`BagError` here, so every
tool says the same) and a ``metadata.yaml`` that is not valid (:attr:`BagLayout.metadata_problem`).
Checking the CRCs is :mod:`.integrity`'s job (it reads the whole file).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from ruamel.yaml import YAML, YAMLError
from ruamel.yaml.error import MarkedYAMLError

from .errors import BagError
from .mcapfile import MAGIC as MCAP_MAGIC

METADATA_NAME = "metadata.yaml"
METADATA_ROOT = "rosbag2_bagfile_information"
# Footer record: opcode 0x02, length 20, summary_start u64, summary_offset_start u64, crc u32.
_FOOTER_PREFIX = b"\x02" + struct.pack("<Q", 20)
_FOOTER_AND_MAGIC_SIZE = 1 + 8 + 20 + len(MCAP_MAGIC)


def resolve_bag_dir(path: Path | str) -> Path:
    """Return the bag directory for ``path`` (the directory itself, or an .mcap file in it).

    Raises:
        BagError: ``path`` does not exist or is neither a directory nor an ``.mcap`` file.
    """
    candidate = Path(path)
    if not candidate.exists():
        raise BagError(f"bag {candidate} does not exist")
    if candidate.is_file():
        if candidate.suffix != ".mcap":
            raise BagError(f"bag {candidate} must be a bag directory or its .mcap file")
        return candidate.parent
    if not candidate.is_dir():
        raise BagError(f"bag {candidate} is neither a directory nor an .mcap file")
    return candidate


def find_mcap(bag_dir: Path) -> Path:
    """Return the one ``.mcap`` data file of ``bag_dir`` (backups ``*.mcap.orig*`` are ignored).

    Raises:
        BagError: there is no ``.mcap`` file, or more than one (not a bag this package wrote).
    """
    files = sorted(p for p in bag_dir.glob("*.mcap") if p.is_file())
    if not files:
        raise BagError(f"bag {bag_dir} holds no .mcap file")
    if len(files) > 1:
        names = ", ".join(p.name for p in files)
        raise BagError(f"bag {bag_dir} holds {len(files)} .mcap files ({names}); expected one")
    return files[0]


def mcap_is_complete(mcap_path: Path) -> bool:
    """True when the MCAP file starts with the magic and ends with a footer and the magic.

    This is what a closed writer leaves; a killed writer leaves neither footer nor end magic.
    """
    try:
        size = mcap_path.stat().st_size
        if size < len(MCAP_MAGIC) + _FOOTER_AND_MAGIC_SIZE:
            return False
        with mcap_path.open("rb") as stream:
            head = stream.read(len(MCAP_MAGIC))
            stream.seek(-_FOOTER_AND_MAGIC_SIZE, 2)
            tail = stream.read()
    except OSError as err:
        raise BagError(f"cannot read {mcap_path}: {err.strerror}") from err
    return (
        head == MCAP_MAGIC
        and tail.endswith(MCAP_MAGIC)
        and tail.startswith(_FOOTER_PREFIX)
    )


def check_mcap_magic(mcap_path: Path) -> None:
    """Refuse a file that is not MCAP: eight bytes or more, not starting with the magic.

    A shorter file is what a recorder killed at once leaves (truncated, not foreign).

    Raises:
        BagError: the file is not MCAP, or cannot be read.
    """
    try:
        with mcap_path.open("rb") as stream:
            head = stream.read(len(MCAP_MAGIC))
    except OSError as err:
        raise BagError(f"cannot read {mcap_path}: {err.strerror}") from err
    if len(head) == len(MCAP_MAGIC) and head != MCAP_MAGIC:
        raise BagError(f"{mcap_path} is not an MCAP file (bad magic {head!r})")


def _yaml_error_text(err: YAMLError) -> str:
    """ruamel's multi-line error as one line: the problem and where."""
    if isinstance(err, MarkedYAMLError):
        problem = err.problem or err.context or type(err).__name__
        mark = err.problem_mark or err.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        return f"{problem}{where}"
    return " ".join(str(err).split())


def parse_metadata_text(text: str, where: Path | str) -> dict:
    """The ``rosbag2_bagfile_information`` mapping of a ``metadata.yaml`` text.

    Raises:
        BagError: one line naming ``where`` and the problem (invalid YAML, wrong structure).
    """
    try:
        document = YAML(typ="safe").load(text)
    except YAMLError as err:
        raise BagError(f"{where} is not valid YAML ({_yaml_error_text(err)})") from err
    info = document.get(METADATA_ROOT) if isinstance(document, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{where} has no {METADATA_ROOT} mapping")
    return info


def read_metadata_file(metadata_path: Path) -> dict:
    """Parse a bag's ``metadata.yaml`` (see :func:`parse_metadata_text`)."""
    try:
        text = metadata_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        reason = err.strerror if isinstance(err, OSError) else f"not UTF-8 text ({err.reason})"
        raise BagError(f"cannot read {metadata_path}: {reason}") from err
    return parse_metadata_text(text, metadata_path)


@lru_cache(maxsize=64)
def _metadata_problem(path: str, inode: int, mtime_ns: int, size: int) -> str | None:
    """Why ``metadata.yaml`` at ``path`` is unusable (None if it is fine), cached per version
    of the file: ruamel's parser takes tens of ms, and every reader inspects the layout."""
    _ = inode, mtime_ns, size  # the cache key: a changed file is parsed again
    try:
        read_metadata_file(Path(path))
    except BagError as err:
        return str(err)
    return None


@dataclass(frozen=True)
class BagLayout:
    """The files of one bag and what is wrong with them, if anything.

    Attributes:
        metadata_problem: why ``metadata.yaml`` cannot be used although it exists (invalid
            YAML, wrong structure); None when it is fine or missing.
    """

    bag_dir: Path
    mcap_path: Path
    has_metadata: bool
    mcap_complete: bool
    metadata_problem: str | None = None

    @property
    def metadata_path(self) -> Path:
        return self.bag_dir / METADATA_NAME

    @property
    def metadata_ok(self) -> bool:
        return self.has_metadata and self.metadata_problem is None

    @property
    def needs_repair(self) -> bool:
        return not (self.metadata_ok and self.mcap_complete)

    def problems(self) -> list[str]:
        """Human-readable list of what is missing or damaged (empty for an intact bag)."""
        found = []
        if not self.has_metadata:
            found.append(f"{METADATA_NAME} is missing")
        elif self.metadata_problem is not None:
            found.append(self.metadata_problem)
        if not self.mcap_complete:
            found.append(f"{self.mcap_path.name} is truncated (no footer)")
        return found

    def require_metadata(self) -> None:
        """Raise the one-line :class:`BagError` of a damaged ``metadata.yaml``, if it is."""
        if self.metadata_problem is not None:
            raise BagError(
                f"{self.metadata_problem}; `./scanner bag repair {self.bag_dir}` rebuilds it "
                f"from {self.mcap_path.name}"
            )


def inspect_layout(path: Path | str) -> BagLayout:
    """Locate the files of the bag at ``path`` and check them (see :class:`BagLayout`).

    Raises:
        BagError: no bag at ``path``, or its data file is not MCAP (:func:`check_mcap_magic`).
    """
    bag_dir = resolve_bag_dir(path)
    mcap_path = find_mcap(bag_dir)
    check_mcap_magic(mcap_path)
    metadata_path = bag_dir / METADATA_NAME
    has_metadata = metadata_path.is_file()
    problem = None
    if has_metadata:
        stat = metadata_path.stat()
        problem = _metadata_problem(str(metadata_path), stat.st_ino, stat.st_mtime_ns, stat.st_size)
    return BagLayout(
        bag_dir=bag_dir,
        mcap_path=mcap_path,
        has_metadata=has_metadata,
        mcap_complete=mcap_is_complete(mcap_path),
        metadata_problem=problem,
    )
