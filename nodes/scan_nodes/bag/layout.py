"""Where the parts of a rosbag2 bag are, and whether they are complete.

A bag written by :class:`~scan_nodes.bag.writer.BagWriter` is a directory ``NAME/`` holding
``NAME.mcap`` and ``metadata.yaml``.  ``metadata.yaml`` is written last, after the MCAP file
has been closed with its summary and footer; a recorder killed before that leaves a bag
without ``metadata.yaml`` and with an MCAP file that ends mid-record.  This module tells
those cases apart without reading the messages.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from .errors import BagError

MCAP_MAGIC = b"\x89MCAP0\r\n"
METADATA_NAME = "metadata.yaml"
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


@dataclass(frozen=True)
class BagLayout:
    """The files of one bag and what is wrong with them, if anything."""

    bag_dir: Path
    mcap_path: Path
    has_metadata: bool
    mcap_complete: bool

    @property
    def metadata_path(self) -> Path:
        return self.bag_dir / METADATA_NAME

    @property
    def needs_repair(self) -> bool:
        return not (self.has_metadata and self.mcap_complete)

    def problems(self) -> list[str]:
        """Human-readable list of what is missing (empty for an intact bag)."""
        found = []
        if not self.has_metadata:
            found.append(f"{METADATA_NAME} is missing")
        if not self.mcap_complete:
            found.append(f"{self.mcap_path.name} is truncated (no footer)")
        return found


def inspect_layout(path: Path | str) -> BagLayout:
    """Locate the files of the bag at ``path`` and check them (see :class:`BagLayout`)."""
    bag_dir = resolve_bag_dir(path)
    mcap_path = find_mcap(bag_dir)
    return BagLayout(
        bag_dir=bag_dir,
        mcap_path=mcap_path,
        has_metadata=(bag_dir / METADATA_NAME).is_file(),
        mcap_complete=mcap_is_complete(mcap_path),
    )
