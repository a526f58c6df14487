"""Mapping results as an MCAP that opens in Foxglove (``tcmap map --mcap-out``).

Topics (log time = publish time = the frame's header stamp):

- ``/tcmap/tracked_points`` ``foxglove.PointCloud``: X(k), fields x, y, z (float32, m, camera
  optical frame) and ``error`` (float32, m, ‖E(k)[m]‖ per point) to colour by.
- ``/tcmap/matched_target`` ``foxglove.PointCloud``: Y[Π(k)], the matched target points, same
  fields (so the two clouds correspond point by point).
- ``/tcmap/target`` ``foxglove.PointCloud``: the target vertices Y, once, at the first frame.
- ``/tcmap/error`` JSON (with a JSON schema): ``error_norm`` ‖e(k)‖ (m),
  ``mean_point_error`` (m), ``n_retrieved``, ``k`` — plottable in Foxglove's Plot panel.

The file is written to a temporary sibling and renamed on :meth:`ResultsMcap.close`, which also
finishes the MCAP (summary and index), so an interrupted run leaves a complete file of the
frames done.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import OutputError
from tcmap_cli.io.output import AtomicFile

__all__ = ["ERROR_TOPIC", "MATCHED_TOPIC", "TARGET_TOPIC", "TRACKED_TOPIC", "ResultsMcap"]

TRACKED_TOPIC = "/tcmap/tracked_points"
MATCHED_TOPIC = "/tcmap/matched_target"
TARGET_TOPIC = "/tcmap/target"
ERROR_TOPIC = "/tcmap/error"

_ERROR_SCHEMA = {
    "type": "object",
    "properties": {
        "k": {"type": "integer", "description": "recording frame index"},
        "error_norm": {"type": "number", "description": "‖e(k)‖, m"},
        "mean_point_error": {"type": "number", "description": "mean ‖E(k)[m]‖, m"},
        "n_retrieved": {"type": "integer", "description": "M_ret(k)"},
    },
}


class ResultsMcap:
    """Streams per-frame results into a Foxglove MCAP.

    Parameters
    ----------
    path : destination ``.mcap``.
    frame_id : the coordinate frame of the points (the colour camera's optical frame).
    """

    def __init__(
        self, path: str | os.PathLike[str], frame_id: str = "camera_color_optical_frame"
    ) -> None:
        from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
        from mcap.writer import CompressionType, Writer
        from mcap_protobuf.schema import register_schema

        self.path = Path(path)
        self.frame_id = frame_id or "camera_color_optical_frame"
        self._file = AtomicFile(self.path)
        self._tmp = self._file.tmp
        self._fh = self._tmp.open("wb")
        self._writer = Writer(self._fh, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="tcmap")
        cloud_schema = register_schema(self._writer, PointCloud)
        err_schema = self._writer.register_schema(
            name="tcmap.Error", encoding="jsonschema", data=json.dumps(_ERROR_SCHEMA).encode()
        )
        self._ch = {
            t: self._writer.register_channel(t, "protobuf", cloud_schema)
            for t in (TRACKED_TOPIC, MATCHED_TOPIC, TARGET_TOPIC)
        }
        self._ch[ERROR_TOPIC] = self._writer.register_channel(ERROR_TOPIC, "json", err_schema)
        self._seq = 0
        self._closed = False
        self.n_frames = 0

    def _cloud(self, stamp_ns: int, points: NDArray[np.float64], error: NDArray[np.float64]) -> Any:
        from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
        from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
        from google.protobuf.timestamp_pb2 import Timestamp

        f32 = PackedElementField.FLOAT32
        data = np.column_stack([points, error]).astype("<f4")
        msg = PointCloud(
            timestamp=Timestamp(seconds=stamp_ns // 10**9, nanos=stamp_ns % 10**9),
            frame_id=self.frame_id,
            point_stride=16,
            fields=[
                PackedElementField(name=n, offset=4 * i, type=f32)
                for i, n in enumerate(("x", "y", "z", "error"))
            ],
            data=data.tobytes(),
        )
        msg.pose.orientation.w = 1.0
        return msg

    def _write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        try:
            self._writer.add_message(
                self._ch[topic], log_time=stamp_ns, publish_time=stamp_ns, data=data,
                sequence=self._seq,
            )  # fmt: skip
        except OSError as err:  # a full disk: name the destination, not the temporary file
            msg = f"{self.path}: cannot write ({err.strerror or err})"
            raise OutputError(msg) from err
        self._seq += 1

    def write_frame(
        self,
        k: int,
        stamp: float,
        tracked_points: NDArray[np.float64],
        matched_points: NDArray[np.float64],
        target_vertices: NDArray[np.float64],
        n_retrieved: int,
    ) -> None:
        """Write one mapped frame.

        Parameters
        ----------
        k : recording frame index. stamp : s, header stamp.
        tracked_points : X(k) (M, 3) float64, m, camera optical frame.
        matched_points : Y[Π(k)] (M, 3) float64, m.
        target_vertices : Y (N, 3) float64, m (written once, with the first frame).
        n_retrieved : M_ret(k).
        """
        stamp_ns = round(stamp * 1e9)
        err = np.linalg.norm(tracked_points - matched_points, axis=1)
        if self.n_frames == 0:
            zeros = np.zeros(len(target_vertices))
            cloud = self._cloud(stamp_ns, target_vertices, zeros)
            self._write(TARGET_TOPIC, stamp_ns, cloud.SerializeToString())
        self._write(
            TRACKED_TOPIC, stamp_ns, self._cloud(stamp_ns, tracked_points, err).SerializeToString()
        )
        self._write(
            MATCHED_TOPIC, stamp_ns, self._cloud(stamp_ns, matched_points, err).SerializeToString()
        )
        scalar = {
            "k": int(k),
            "error_norm": float(np.linalg.norm(err)),
            "mean_point_error": float(err.mean()),
            "n_retrieved": int(n_retrieved),
        }
        self._write(ERROR_TOPIC, stamp_ns, json.dumps(scalar).encode())
        self.n_frames += 1

    def close(self) -> Path:
        """Finish the MCAP and rename it into place; idempotent."""
        if not self._closed:
            self._closed = True
            try:
                self._writer.finish()
                self._fh.close()
            except OSError as err:
                self._file.discard()
                msg = f"{self.path}: cannot write ({err.strerror or err})"
                raise OutputError(msg) from err
            except BaseException:
                self._file.discard()
                raise
            self._file.commit()
        return self.path

    def abort(self) -> None:
        """Drop the temporary file without writing the destination."""
        if not self._closed:
            self._closed = True
            self._fh.close()
            self._file.discard()
