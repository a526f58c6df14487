"""MCAP decoder factories tcmap adds: ros2idl (through rosbags) and JSON."""

from __future__ import annotations

import numpy as np

from tcmap_cli.io import open_recording
from tests.io import recwriters as rw
from tests.io.scene import make_frame

SEP = "=" * 80
IDL_IMAGE = f"""#include "std_msgs/msg/Header.idl"
module sensor_msgs {{ module msg {{
  struct Image {{
    std_msgs::msg::Header header;
    uint32 height; uint32 width; string encoding; uint8 is_bigendian; uint32 step;
    sequence<uint8> data;
  }};
}}; }};
{SEP}
IDL: std_msgs/msg/Header
#include "builtin_interfaces/msg/Time.idl"
module std_msgs {{ module msg {{
  struct Header {{ builtin_interfaces::msg::Time stamp; string frame_id; }};
}}; }};
{SEP}
IDL: builtin_interfaces/msg/Time
module builtin_interfaces {{ module msg {{
  struct Time {{ int32 sec; uint32 nanosec; }};
}}; }};
"""


def test_ros2idl_schemas_are_decoded(tmp_path):
    """Images with ros2idl schemas (which mcap_ros2 cannot parse) read like ros2msg ones."""
    from mcap.writer import Writer

    frames = [make_frame(k, 32, 24) for k in range(2)]
    store = rw._store(False)
    path = tmp_path / "idl.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="t")
        sid = w.register_schema("sensor_msgs/msg/Image", "ros2idl", IDL_IMAGE.encode())
        chans = {}
        for topic, t, msgtype, msg in rw.ros_stream(frames, "raw", rw.ROS2_NS, False):
            if topic not in chans:
                if msgtype == "sensor_msgs/msg/Image":
                    s = sid
                else:
                    text = store.generate_msgdef(msgtype, ros_version=2)[0]
                    s = w.register_schema(msgtype, "ros2msg", text.encode())
                chans[topic] = w.register_channel(topic, "cdr", s)
            w.add_message(
                chans[topic],
                log_time=t,
                data=bytes(store.serialize_cdr(msg, msgtype)),
                publish_time=t,
            )
        w.finish()
    with open_recording(path) as rec:
        got = list(rec.frames())
    assert len(got) == 2
    for g, want in zip(got, frames, strict=True):
        assert np.array_equal(g.color, want.color)
        np.testing.assert_allclose(np.nan_to_num(g.depth), np.nan_to_num(want.depth), atol=1e-6)
