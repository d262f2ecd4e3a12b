"""Read a bag with the independent `rosbags` reader: {topic: [message, ...]}."""

from pathlib import Path


def read_bag(path):
    from rosbags.highlevel import AnyReader

    out = {}
    with AnyReader([Path(path)]) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out
