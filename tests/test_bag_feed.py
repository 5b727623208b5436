"""One pass over a bag dealt out by topic (``RawMessageFeed``): each lane gives what its own
reader would, in the same order, from one reader of the bag."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import serialised

from scan_nodes.bag import SCAN_TOPICS, BagError, BagReader, BagWriter
from scan_nodes.bag.reader import RawMessageFeed

COUNT = 300
LANES = (["/large/state", "/large/command"], ["/small/state"], ["/scan/point", "/large/demand"])


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("feed") / "bag"
    with BagWriter(path, SCAN_TOPICS, chunk_size=4096, flush_interval_s=None) as writer:
        for record in serialised(COUNT):
            writer.write(*record)
    return path


def test_each_lane_gives_what_its_own_reader_gives(bag: Path) -> None:
    with BagReader(bag) as reader:
        expected = [list(reader.iter_raw(topics)) for topics in LANES]
    with BagReader(bag) as reader:
        feed = RawMessageFeed(reader)
        lanes = [feed.lane(topics) for topics in LANES]
        got: list[list] = [[] for _ in LANES]
        # Taken in turns, one message at a time, as stand-ins in lockstep take theirs.
        active = set(range(len(LANES)))
        while active:
            for k in sorted(active):
                message = next(lanes[k], None)
                if message is None:
                    active.discard(k)
                else:
                    got[k].append(message)
    assert all(expected), "each lane has messages"
    assert got == expected


def test_a_lane_asked_for_after_reading_began_is_refused(bag: Path) -> None:
    with BagReader(bag) as reader:
        feed = RawMessageFeed(reader)
        next(feed.lane(["/large/state"]))
        with pytest.raises(BagError, match="after reading began"):
            feed.lane(["/small/state"])


def test_a_topic_in_two_lanes_is_refused(bag: Path) -> None:
    with BagReader(bag) as reader:
        feed = RawMessageFeed(reader)
        feed.lane(["/large/state"])
        with pytest.raises(BagError, match="in another lane"):
            feed.lane(["/large/state", "/small/state"])


def test_a_topic_not_in_the_bag_is_refused(bag: Path) -> None:
    with BagReader(bag) as reader:
        with pytest.raises(BagError, match="not in bag"):
            RawMessageFeed(reader).lane(["/no/such"])
