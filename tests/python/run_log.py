"""A run log's DAQ channels, read with the official MCAP reader: shared by the tests' scripts."""

import json

from mcap.reader import make_reader


def read_log(path):
    """The `/daq/sample` and `/daq/command` messages of the MCAP log at `path`, each list in time
    order, as the JSON objects the log holds."""
    samples, commands = [], []
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(
            topics=["/daq/sample", "/daq/command"]
        ):
            body = json.loads(message.data)
            (samples if channel.topic == "/daq/sample" else commands).append(body)
    samples.sort(key=lambda b: b["t_s"])
    commands.sort(key=lambda b: b["t_s"])
    return samples, commands
