#!/usr/bin/env python3
"""Validate the Foxglove channels of an MCAP log against Foxglove's published JSON Schemas.

Usage: foxglove_check.py FILE SCHEMA_DIR ROOT_FRAME

SCHEMA_DIR holds the npm package @foxglove/schemas' schemas as JSON (tools/foxglove-schemas.sh
--dir). Every message on a channel whose schema is named foxglove.* is validated with Python
`jsonschema` (PyPI) against the package's file of that name, never against the copy embedded in
the log (which must equal it). Then the frame ids: the /tf transforms must form a tree (every
child one parent, no cycle) rooted at ROOT_FRAME, and every frame id a message names must be in
that tree.

Prints one JSON object: per topic the schema and the message count, the number of messages
validated, the frames and edges of the tree, and a list of errors (empty when all is well).
"""

import json
import sys

import jsonschema
from mcap.reader import make_reader


def main() -> None:
    path, schema_dir, root = sys.argv[1], sys.argv[2], sys.argv[3]
    errors: list[str] = []
    validators: dict[str, jsonschema.protocols.Validator] = {}
    topics: dict[str, dict] = {}
    parent: dict[str, str] = {}
    named: dict[str, set] = {}
    validated = 0
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages():
            if schema is None or not schema.name.startswith("foxglove."):
                continue
            name = schema.name.split(".", 1)[1]
            if name not in validators:
                with open(f"{schema_dir}/{name}.json") as sf:
                    published = json.load(sf)
                if json.loads(schema.data) != published:
                    errors.append(f"{schema.name}: the log's schema differs from the package's")
                cls = jsonschema.validators.validator_for(published)
                cls.check_schema(published)
                validators[name] = cls(published)
            if schema.encoding != "jsonschema" or channel.message_encoding != "json":
                errors.append(f"{channel.topic}: encodings {schema.encoding}/{channel.message_encoding}")
            t = topics.setdefault(channel.topic, {"schema": schema.name, "count": 0})
            t["count"] += 1
            msg = json.loads(message.data)
            for e in validators[name].iter_errors(msg):
                if len(errors) < 50:
                    errors.append(f"{channel.topic} @ {message.log_time}: {e.json_path}: {e.message}")
            validated += 1
            if name == "FrameTransforms":
                for tf in msg["transforms"]:
                    c, p = tf["child_frame_id"], tf["parent_frame_id"]
                    if parent.setdefault(c, p) != p:
                        errors.append(f"frame {c} has two parents: {parent[c]} and {p}")
            elif name == "SceneUpdate":
                for e in msg["entities"]:
                    named.setdefault(e["frame_id"], set()).add(channel.topic)
            elif "frame_id" in msg:
                named.setdefault(msg["frame_id"], set()).add(channel.topic)
    # Every frame reaches the root, without a cycle.
    frames = set(parent) | set(parent.values()) | {root}
    for f in sorted(frames):
        seen = [f]
        while seen[-1] in parent:
            nxt = parent[seen[-1]]
            if nxt in seen:
                errors.append(f"cycle through {nxt}")
                break
            seen.append(nxt)
        if seen[-1] != root:
            errors.append(f"frame {f} does not reach {root} (ends at {seen[-1]})")
    for f, where in sorted(named.items()):
        if f not in frames:
            errors.append(f"frame id {f!r} used on {sorted(where)} is not in the transform tree")
    print(
        json.dumps(
            {
                "topics": topics,
                "validated": validated,
                "frames": len(frames),
                "edges": len(parent),
                "named_frames": sorted(named),
                "errors": errors,
            }
        )
    )


if __name__ == "__main__":
    main()
