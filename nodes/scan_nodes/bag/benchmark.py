"""Micro-benchmark of bag writing and reading (not a test: speeds vary with the machine).

Run: ``PYTHONPATH=nodes python -m scan_nodes.bag.benchmark [--messages N] [--compression C]``.
Measures messages per second for: writing already-serialised CDR (the recorder's path),
serialising and writing message objects, loading into columns with each decoder, and
verifying the file's CRCs (what ``bag info`` does first); and the size of the MCAP file.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from .errors import BagArgumentError
from .integrity import verify_mcap
from .mcapfile import COMPRESSIONS
from .reader import load_bag
from .reader_mcap import load_bag_mcap
from .samples import sample_stream
from .typesys import SCAN_TOPICS, scanner_typestore
from .writer import DEFAULT_CHUNK_SIZE, DEFAULT_COMPRESSION, BagWriter


def measure_throughput(
    message_count: int = 200_000, *, chunk_size: int = DEFAULT_CHUNK_SIZE, repeat: int = 3,
    compression: str = DEFAULT_COMPRESSION,
) -> dict[str, float]:
    """Messages per second (best of ``repeat``) of each bag operation on sample messages,
    and ``file_bytes``, the size of the MCAP file written.

    The samples cycle over all ten scanner topics, so the sizes are the graph's mix.
    """
    if message_count < 1 or repeat < 1:
        raise BagArgumentError(f"message_count and repeat must be >= 1, got {message_count}, {repeat}")
    typestore = scanner_typestore()
    # Build a pool of distinct messages and cycle it: generating 200k objects would dominate.
    pool = sample_stream(min(message_count, 2_000))
    stream = [pool[i % len(pool)] for i in range(message_count)]
    raw = [
        (m.topic, 1_000 + i * 100_000, bytes(typestore.serialize_cdr(m.message, SCAN_TOPICS[m.topic])))
        for i, m in enumerate(stream)
    ]
    rates: dict[str, list[float]] = {"write_raw": [], "write_message": [], "load_bag": [],
                                     "load_bag_mcap": [], "verify_mcap": []}
    file_bytes = 0
    with tempfile.TemporaryDirectory(prefix="bag-bench-") as tmp:
        for attempt in range(repeat):
            raw_bag = Path(tmp) / f"raw{attempt}"
            start = time.perf_counter()
            with BagWriter(raw_bag, SCAN_TOPICS, chunk_size=chunk_size,
                           compression=compression) as writer:
                write = writer.write
                for topic, timestamp, cdr in raw:
                    write(topic, timestamp, cdr)
            rates["write_raw"].append(message_count / (time.perf_counter() - start))

            msg_bag = Path(tmp) / f"msg{attempt}"
            start = time.perf_counter()
            with BagWriter(msg_bag, SCAN_TOPICS, chunk_size=chunk_size,
                           compression=compression) as writer:
                for i, sample in enumerate(stream):
                    writer.write_message(sample.topic, 1_000 + i * 100_000, sample.message)
            rates["write_message"].append(message_count / (time.perf_counter() - start))

            start = time.perf_counter()
            load_bag(raw_bag)
            rates["load_bag"].append(message_count / (time.perf_counter() - start))
            start = time.perf_counter()
            load_bag_mcap(raw_bag)
            rates["load_bag_mcap"].append(message_count / (time.perf_counter() - start))
            start = time.perf_counter()
            verify_mcap(raw_bag / f"{raw_bag.name}.mcap")
            rates["verify_mcap"].append(message_count / (time.perf_counter() - start))
            file_bytes = (raw_bag / f"{raw_bag.name}.mcap").stat().st_size
    return {**{name: max(values) for name, values in rates.items()}, "file_bytes": file_bytes}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--messages", type=int, default=200_000, help="messages per run")
    parser.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE, help="bytes")
    parser.add_argument("--repeat", type=int, default=3, help="runs; the best is reported")
    parser.add_argument("--compression", choices=list(COMPRESSIONS), default=DEFAULT_COMPRESSION,
                        help=f"chunk compression (default {DEFAULT_COMPRESSION})")
    args = parser.parse_args(argv)
    rates = measure_throughput(args.messages, chunk_size=args.chunk_size, repeat=args.repeat,
                               compression=args.compression)
    file_bytes = int(rates.pop("file_bytes"))
    print(f"bag throughput, {args.messages} messages over {len(SCAN_TOPICS)} topics, "
          f"chunk {args.chunk_size} B, compression {args.compression}, best of {args.repeat}:")
    for name, rate in rates.items():
        print(f"  {name:<14} {rate / 1000:8.1f} k msg/s")
    print(f"  {'file size':<14} {file_bytes / 2**20:8.2f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
