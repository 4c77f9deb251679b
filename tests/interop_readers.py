"""Readers of the exports that share no code with the writers: the plain mcap reader with
Foxglove's published protobuf classes, rosbags' reader, and the mcap ROS 2 decoder."""
from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

from foxglove_schemas_protobuf import (CameraCalibration_pb2, CompressedImage_pb2,
                                       FrameTransforms_pb2, Grid_pb2, Log_pb2, SceneUpdate_pb2)
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

PROTO = {"foxglove.SceneUpdate": SceneUpdate_pb2.SceneUpdate,
         "foxglove.FrameTransforms": FrameTransforms_pb2.FrameTransforms,
         "foxglove.Grid": Grid_pb2.Grid,
         "foxglove.CompressedImage": CompressedImage_pb2.CompressedImage,
         "foxglove.CameraCalibration": CameraCalibration_pb2.CameraCalibration,
         "foxglove.Log": Log_pb2.Log}


def decode_foxglove(schema_name: str, encoding: str, data: bytes):
    if encoding == "protobuf":
        m = PROTO[schema_name]()
        m.ParseFromString(data)
        return m
    assert encoding == "jsonschema", encoding
    return json.loads(data)


def read_foxglove(path: Path) -> dict[str, list]:
    """topic -> [(log_time_ns, decoded message)] for every channel of the file."""
    out = defaultdict(list)
    with open(path, "rb") as f:
        for schema, channel, msg in make_reader(f).iter_messages():
            if schema.encoding == "jsonschema":
                assert channel.message_encoding == "json"
            out[channel.topic].append((msg.log_time,
                                       decode_foxglove(schema.name, schema.encoding, msg.data)))
    return out


def with_rosbags(path: Path) -> dict[str, list]:
    """topic -> [(stamp_ns, msgtype, message)] through rosbags' reader (file or bag folder)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    out = defaultdict(list)
    with Reader(path) as r:
        for conn, t, raw in r.messages():
            assert conn.msgdef.format.name == "MSG"          # ros2msg schemas
            out[conn.topic].append((t, conn.msgtype, store.deserialize_cdr(raw, conn.msgtype)))
    return out


def with_mcap_ros2(path: Path) -> dict[str, list]:
    """The same through the mcap ROS 2 decoder (an .mcap storage file)."""
    out = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for schema, channel, msg, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            out[channel.topic].append((msg.log_time, schema.name, decoded))
    return out
