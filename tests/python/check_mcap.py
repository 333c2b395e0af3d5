"""Read a beamtwin MCAP log with the official Python `mcap` reader (the one Foxglove's tools
use) and check what a Foxglove user relies on: every channel has a jsonschema schema, every
message is JSON that carries the schema's required fields, log times are the sample times,
and the `beamtwin` metadata record holds the configs.

usage: python3 check_mcap.py LOG.mcap EXPECTED_SAMPLES [TOPIC ...]

Every channel the log lists must carry messages; each TOPIC given must be among them.
"""

import json
import sys

from mcap.reader import make_reader


def main(path: str, expected_samples: int, topics: list[str]) -> None:
    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None, "no summary section"
        for schema in summary.schemas.values():
            assert schema.encoding == "jsonschema", schema
            json.loads(schema.data)
        for ch in summary.channels.values():
            assert ch.message_encoding == "json", ch
        for schema, channel, message in reader.iter_messages():
            body = json.loads(message.data)
            required = json.loads(schema.data)["required"]
            missing = [k for k in required if k not in body]
            assert not missing, f"{channel.topic}: missing {missing}"
            if "t_s" in body:
                assert abs(message.log_time - body["t_s"] * 1e9) < 1.0, channel.topic
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert counts.get("/daq/sample") == expected_samples, counts
    assert counts.get("/daq/command") == expected_samples, counts
    assert counts.get("/run/meta") == 1, counts
    listed = {ch.topic for ch in summary.channels.values()}
    empty = sorted(listed - set(counts))
    assert not empty, f"channels registered without messages: {empty}"
    missing = [t for t in topics if t not in counts]
    assert not missing, f"expected channels missing: {missing} (have {sorted(counts)})"
    assert "[signal_chain]" in meta["beamtwin"]["rig_toml"], "rig config in metadata"
    print(f"{path}: official mcap reader OK: {counts}")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3:])
