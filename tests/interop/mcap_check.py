#!/usr/bin/env python3
"""Independent validation of an MCAP file written by apprentice (Python `mcap` 1.6 from PyPI).

Usage: mcap_check.py FILE [--prefix] [--messages]

Prints one JSON object on stdout:
  complete      the file ends with a footer and magic (False for a truncated prefix)
  error         why reading stopped early (only with --prefix; otherwise errors raise, exit 1)
  header        profile, library
  schemas       id, name, encoding, size, crc32 of the data
  channels      id, topic, message_encoding, schema_id, metadata
  messages      count, bytes, per-topic counts; with --messages a list of
                [topic, sequence, log_time, publish_time, size, crc32] in file order
  attachments   name, media_type, size, crc32 of the data, stored record CRC checked
  metadata      name, key/values
  summary       (complete files) statistics message count and per-channel counts, as the
                indexed reader sees them, and the number of messages it iterates
  json          JSON-encoded messages: how many parse, how many lack a required top-level key

CRC checks: chunk and data-section CRCs by the mcap stream reader (validate_crcs=True), chunk
CRCs again by the seeking reader, attachment and summary-section CRCs here from the raw bytes
(the Python reader skips those).
"""

import json
import struct
import sys
import zlib

from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

MAGIC = b"\x89MCAP0\r\n"


def raw_checks(data: bytes) -> dict:
    """Attachment and summary CRCs from the top-level records."""
    out = {"attachment_crcs_ok": 0, "summary_crc": "absent"}
    pos = 8
    data_end_seen = None
    while pos + 9 <= len(data):
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body = data[pos + 9 : pos + 9 + length]
        if len(body) < length:
            break
        if op == 0x09:
            (stored,) = struct.unpack_from("<I", body, len(body) - 4)
            if stored != 0 and zlib.crc32(body[:-4]) != stored:
                raise SystemExit(f"attachment CRC mismatch at offset {pos}")
            out["attachment_crcs_ok"] += 1
        if op == 0x0F:
            data_end_seen = pos + 9 + length
        if op == 0x02:
            summary_start, _, stored = struct.unpack_from("<QQI", body, 0)
            if summary_start and stored:
                computed = zlib.crc32(data[summary_start : pos + 9 + 16])
                if computed != stored:
                    raise SystemExit(f"summary CRC mismatch: stored {stored:#x} computed {computed:#x}")
                out["summary_crc"] = "ok"
            break
        pos += 9 + length
    out["data_end_offset"] = data_end_seen
    return out


def main() -> None:
    args = sys.argv[1:]
    path = args[0]
    prefix = "--prefix" in args
    want_messages = "--messages" in args
    with open(path, "rb") as f:
        raw = f.read()
    result = {
        "complete": False,
        "error": None,
        "header": None,
        "schemas": [],
        "channels": [],
        "messages": {"count": 0, "bytes": 0, "by_topic": {}},
        "attachments": [],
        "metadata": [],
        "json": {"parsed": 0, "missing_keys": 0},
    }
    if want_messages:
        result["messages"]["list"] = []
    channels = {}
    schemas = {}
    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False, emit_chunks=False, validate_crcs=True)
        try:
            for r in reader.records:
                if isinstance(r, Header):
                    result["header"] = {"profile": r.profile, "library": r.library}
                elif isinstance(r, Schema):
                    if r.id not in schemas:
                        schemas[r.id] = r
                        result["schemas"].append(
                            {
                                "id": r.id,
                                "name": r.name,
                                "encoding": r.encoding,
                                "size": len(r.data),
                                "crc32": zlib.crc32(r.data),
                            }
                        )
                elif isinstance(r, Channel):
                    if r.id not in channels:
                        channels[r.id] = r
                        result["channels"].append(
                            {
                                "id": r.id,
                                "topic": r.topic,
                                "message_encoding": r.message_encoding,
                                "schema_id": r.schema_id,
                                "metadata": dict(r.metadata),
                            }
                        )
                elif isinstance(r, Message):
                    ch = channels[r.channel_id]
                    m = result["messages"]
                    m["count"] += 1
                    m["bytes"] += len(r.data)
                    m["by_topic"][ch.topic] = m["by_topic"].get(ch.topic, 0) + 1
                    if want_messages:
                        m["list"].append(
                            [ch.topic, r.sequence, r.log_time, r.publish_time, len(r.data), zlib.crc32(r.data)]
                        )
                    if ch.message_encoding == "json":
                        v = json.loads(r.data)
                        result["json"]["parsed"] += 1
                        sch = json.loads(schemas[ch.schema_id].data)
                        if any(k not in v for k in sch.get("required", [])):
                            result["json"]["missing_keys"] += 1
                elif isinstance(r, Attachment):
                    result["attachments"].append(
                        {
                            "name": r.name,
                            "media_type": r.media_type,
                            "size": len(r.data),
                            "crc32": zlib.crc32(r.data),
                        }
                    )
                elif isinstance(r, Metadata):
                    result["metadata"].append({"name": r.name, "metadata": dict(r.metadata)})
            result["complete"] = True
        except (McapError, EOFError, struct.error, ValueError, KeyError, zlib.error) as e:
            if not prefix:
                raise
            result["error"] = f"{type(e).__name__}: {e}"
    if result["complete"]:
        result["raw"] = raw_checks(raw)
        with open(path, "rb") as f:
            seeking = make_reader(f, validate_crcs=True)
            summary = seeking.get_summary()
            stats = summary.statistics
            iterated = sum(1 for _ in seeking.iter_messages(log_time_order=False))
            result["summary"] = {
                "message_count": stats.message_count,
                "channel_message_counts": {
                    summary.channels[cid].topic + "#" + str(cid): n
                    for cid, n in stats.channel_message_counts.items()
                },
                "attachment_count": stats.attachment_count,
                "metadata_count": stats.metadata_count,
                "schema_count": stats.schema_count,
                "channel_count": stats.channel_count,
                "iterated_messages": iterated,
                "indexed_attachments": len(summary.attachment_indexes),
                "indexed_metadata": len(summary.metadata_indexes),
            }
    json.dump(result, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
