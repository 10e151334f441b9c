"""An independent check of mocas recordings: Foxglove's official `mcap`
Python package reads FILE with CRC validation and prints one JSON object
(messages per topic, chunks, compression, statistics). Exits 1 with the
reader's error on stderr when the file is not a complete, valid MCAP.

Run from the virtual environment that `cargo xtask setup` makes
(target/venv): python mcap_check.py FILE
"""

import json
import sys

from mcap.reader import SeekingReader


def main() -> int:
    path = sys.argv[1]
    try:
        with open(path, "rb") as f:
            reader = SeekingReader(f, validate_crcs=True)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise ValueError("no summary section with statistics")
            topics = {}
            sequences = []
            first = last = None
            for _schema, channel, message in reader.iter_messages(log_time_order=False):
                topics[channel.topic] = topics.get(channel.topic, 0) + 1
                sequences.append(message.sequence)
                first = message.log_time if first is None else min(first, message.log_time)
                last = message.log_time if last is None else max(last, message.log_time)
            chunks = summary.chunk_indexes
            out = {
                "messages": sum(topics.values()),
                "statistics_messages": summary.statistics.message_count,
                "topics": topics,
                "chunks": len(chunks),
                "compression": sorted({c.compression for c in chunks}),
                "max_chunk_span_s": max(
                    ((c.message_end_time - c.message_start_time) / 1e9 for c in chunks), default=0.0
                ),
                "log_time_first": first,
                "log_time_last": last,
                "sequence_first": min(sequences, default=None),
                "sequence_last": max(sequences, default=None),
                "library": reader.get_header().library,
            }
    except Exception as e:  # the reader's own error, whatever its type
        print(f"{path}: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
