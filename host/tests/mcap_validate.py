"""Every message of a mocas recording against its channel's schema, by
independent readers: Foxglove's official `mcap` package reads FILE (CRCs
checked), `jsonschema` validates each JSON message against its channel's
JSON Schema, and Google's `protobuf` decodes each protobuf message with the
message class built from its channel's FileDescriptorSet, refusing fields
the schema does not know.

Prints one JSON object: per topic, the schema, its encodings, the messages,
how many did not validate and the first error; for `foxglove.FrameTransforms`
the parent>child edges seen, for `foxglove.SceneUpdate` the entities'
frames and the range of their cube counts. Exits 1 if the file cannot be
read at all.

Run from the virtual environment `cargo xtask setup` makes (TARGET/venv):
python mcap_validate.py FILE
"""

import json
import sys

import jsonschema
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.unknown_fields import UnknownFieldSet
from mcap.reader import SeekingReader


def protobuf_class(schema):
    """The message class named by the schema, from its FileDescriptorSet."""
    files = descriptor_pb2.FileDescriptorSet.FromString(schema.data).file
    pool = descriptor_pool.DescriptorPool()
    pending = list(files)
    # Add each file after the files it imports.
    while pending:
        added = False
        for f in list(pending):
            try:
                pool.Add(f)
            except TypeError:
                continue
            pending.remove(f)
            added = True
        if not added:
            raise ValueError(f"unresolvable imports in {[f.name for f in pending]}")
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def unknown_fields(message, path="$"):
    """Paths of the fields in `message` (recursively) that its schema does not
    define."""
    out = []
    if len(UnknownFieldSet(message)) > 0:
        out.append(path)
    for field, value in message.ListFields():
        if field.message_type is None:
            continue
        # protobuf 7 has `is_repeated`; older versions only `label`.
        repeated = getattr(field, "is_repeated", None)
        if repeated is None:
            repeated = field.label == field.LABEL_REPEATED
        if repeated:
            if field.message_type.GetOptions().map_entry:
                continue
            for i, item in enumerate(value):
                out.extend(unknown_fields(item, f"{path}.{field.name}[{i}]"))
        else:
            out.extend(unknown_fields(value, f"{path}.{field.name}"))
    return out


def main() -> int:
    path = sys.argv[1]
    topics = {}
    checkers = {}
    try:
        with open(path, "rb") as f:
            reader = SeekingReader(f, validate_crcs=True)
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                t = topics.get(channel.topic)
                if t is None:
                    t = topics[channel.topic] = {
                        "schema": schema.name if schema else None,
                        "schema_encoding": schema.encoding if schema else None,
                        "message_encoding": channel.message_encoding,
                        "messages": 0,
                        "invalid": 0,
                        "first_error": None,
                    }
                t["messages"] += 1
                if schema is None:
                    # Schemaless (the raw bytes): nothing to validate.
                    continue
                try:
                    if schema.encoding == "jsonschema":
                        if channel.message_encoding != "json":
                            raise ValueError(f"JSON Schema on {channel.message_encoding} messages")
                        check = checkers.get(schema.id)
                        if check is None:
                            document = json.loads(schema.data)
                            cls = jsonschema.validators.validator_for(document)
                            cls.check_schema(document)
                            check = checkers[schema.id] = cls(document)
                        check.validate(json.loads(message.data))
                    elif schema.encoding == "protobuf":
                        if channel.message_encoding != "protobuf":
                            raise ValueError(f"protobuf schema on {channel.message_encoding} messages")
                        cls = checkers.get(schema.id)
                        if cls is None:
                            cls = checkers[schema.id] = protobuf_class(schema)
                        m = cls()
                        m.ParseFromString(message.data)
                        unknown = unknown_fields(m)
                        if unknown:
                            raise ValueError(f"fields the schema does not define at {unknown}")
                        if schema.name == "foxglove.FrameTransforms":
                            edges = t.setdefault("edges", [])
                            for tr in m.transforms:
                                e = f"{tr.parent_frame_id}>{tr.child_frame_id}"
                                if e not in edges:
                                    edges.append(e)
                        elif schema.name == "foxglove.SceneUpdate":
                            frames = t.setdefault("frames", [])
                            for e in m.entities:
                                if e.frame_id not in frames:
                                    frames.append(e.frame_id)
                                n = len(e.cubes)
                                t["cubes_min"] = min(t.get("cubes_min", n), n)
                                t["cubes_max"] = max(t.get("cubes_max", n), n)
                    else:
                        raise ValueError(f"unknown schema encoding {schema.encoding!r}")
                except Exception as e:  # any failure to validate
                    t["invalid"] += 1
                    if t["first_error"] is None:
                        t["first_error"] = f"{type(e).__name__}: {e}"[:400]
    except Exception as e:  # the reader's own error, whatever its type
        print(f"{path}: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print(json.dumps({"topics": topics}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
