"""Fixtures for the simulator tests."""

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from tcmap_cli.io.ros2_mcap_writer import (
    DEFAULT_COLOR_TOPIC,
    DEFAULT_DEPTH_TOPIC,
    DEFAULT_INFO_TOPIC,
)


def _read_recording(path):
    """Frames as (stamp, color, depth metres NaN invalid, K) decoded with mcap + mcap_ros2 only."""
    out = {}
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, ch, _, msg in reader.iter_decoded_messages():
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            entry = out.setdefault(round(stamp * 1e6), {"stamp": stamp})
            if ch.topic == DEFAULT_COLOR_TOPIC:
                entry["color"] = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, 3)
            elif ch.topic == DEFAULT_DEPTH_TOPIC:
                assert msg.encoding == "16UC1"
                mm = np.frombuffer(msg.data, "<u2").reshape(msg.height, msg.width)
                entry["depth"] = np.where(mm > 0, mm / 1000.0, np.nan)
            elif ch.topic == DEFAULT_INFO_TOPIC:
                entry["K"] = np.reshape(msg.k, (3, 3))
    return [out[k] for k in sorted(out)]


@pytest.fixture(scope="session")
def read_recording():
    """Decode a simulated recording with mcap + mcap_ros2 only (independent of tcmap's reader)."""
    return _read_recording
