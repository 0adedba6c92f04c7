#!/usr/bin/env python3
"""Validate the JSON payloads inside an MCAP's JSON copies against the schemas the file carries.

Usage: json_copy_check.py FILE

For every message on a `json` channel, every field whose schema (the channel's `jsonschema`
record) has a `contentSchema` (directly, or on the items of an array) holds JSON text: each text is
parsed and validated with `jsonschema` (draft 2020-12) against that contentSchema, resolved in the
record's own `$defs`. Prints one JSON object: how many texts were validated per topic and field,
and every validation error (topic, field, message).
"""

import json
import sys

from jsonschema import Draft202012Validator
from mcap.reader import make_reader


def content_fields(schema):
    """(field, is_array, contentSchema) for every property carrying JSON text."""
    for name, prop in schema.get("properties", {}).items():
        if "contentSchema" in prop:
            yield name, False, prop["contentSchema"]
        elif prop.get("type") == "array" and "contentSchema" in prop.get("items", {}):
            yield name, True, prop["items"]["contentSchema"]


def main():
    validated, errors = {}, []
    validators = {}
    with open(sys.argv[1], "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding != "json" or schema is None:
                continue
            doc = json.loads(schema.data)
            copy = json.loads(message.data)
            for field, is_array, content in content_fields(doc):
                key = (schema.id, field)
                if key not in validators:
                    root = dict(content)
                    root["$schema"] = "https://json-schema.org/draft/2020-12/schema"
                    root["$defs"] = doc.get("$defs", {})
                    Draft202012Validator.check_schema(root)
                    validators[key] = Draft202012Validator(root)
                texts = copy[field] if is_array else [copy[field]]
                for text in texts:
                    for e in validators[key].iter_errors(json.loads(text)):
                        errors.append({"topic": channel.topic, "field": field, "error": e.message})
                    name = f"{channel.topic}.{field}"
                    validated[name] = validated.get(name, 0) + 1
    print(json.dumps({"validated": validated, "errors": errors[:20], "error_count": len(errors)}))


if __name__ == "__main__":
    main()
