#!/usr/bin/env python3
"""Independent check of a cfswarm recording with Python's `mcap` and `jsonschema` packages.

Usage: check_mcap.py FILE.mcap

Checks that
  - every channel has a JSON Schema (encoding `jsonschema`, a valid schema of type object)
    and JSON messages;
  - every message parses and validates against its channel's schema;
  - log_time == publish_time, and a top-level `timestamp` {sec, nsec} is on the same clock
    (within 1 s of the log time);
  - the well-known topics use the exact Foxglove schema names, and their schemas and messages
    carry the fields Foxglove's published schemas require, with the right JSON types
    (foxglove.SceneUpdate, foxglove.FrameTransforms, foxglove.PosesInFrame, foxglove.Log);
  - the run metadata (`cfswarm.run`) and the profile attachment are present.
Exit status: 0 all good, 1 problems found (listed), 2 usage or unreadable file,
3 a required Python package is missing.
"""

import json
import sys

try:
    import jsonschema
    from mcap.reader import make_reader
except ImportError as e:  # pragma: no cover - exercised when the packages are absent
    print(
        f"missing Python package ({e}); install with: pip install mcap jsonschema",
        file=sys.stderr,
    )
    sys.exit(3)

# Required fields, as in Foxglove's published JSON schemas.
TIME = ("time", None)
FOXGLOVE_REQUIRED = {
    "foxglove.SceneUpdate": ["deletions", "entities"],
    "foxglove.FrameTransforms": ["transforms"],
    "foxglove.PosesInFrame": ["timestamp", "frame_id", "poses"],
    "foxglove.Log": ["timestamp", "level", "message", "name", "file", "line"],
}
ENTITY_FIELDS = [
    "timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows", "cubes",
    "spheres", "cylinders", "lines", "triangles", "texts", "models",
]


class Problems:
    def __init__(self):
        self.items = []

    def add(self, where, what):
        self.items.append(f"{where}: {what}")


def is_num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def is_int(v):
    return isinstance(v, int) and not isinstance(v, bool)


def check_time(p, where, v, duration=False):
    if not isinstance(v, dict) or set(v) != {"sec", "nsec"}:
        return p.add(where, f"expected {{sec, nsec}}, got {v!r}")
    if not (is_int(v["sec"]) and is_int(v["nsec"]) and 0 <= v["nsec"] < 1_000_000_000):
        return p.add(where, f"bad time {v!r}")
    if not duration and v["sec"] < 0:
        p.add(where, f"negative time {v!r}")


def check_fields(p, where, v, fields):
    if not isinstance(v, dict):
        p.add(where, f"expected an object, got {type(v).__name__}")
        return False
    missing = [f for f in fields if f not in v]
    if missing:
        p.add(where, f"missing {missing}")
        return False
    return True


def check_vec(p, where, v, keys="xyz"):
    if check_fields(p, where, v, list(keys)):
        for k in keys:
            if not is_num(v[k]):
                p.add(f"{where}.{k}", f"not a number: {v[k]!r}")


def check_pose(p, where, v):
    if check_fields(p, where, v, ["position", "orientation"]):
        check_vec(p, f"{where}.position", v["position"])
        check_vec(p, f"{where}.orientation", v["orientation"], "xyzw")


def check_color(p, where, v):
    check_vec(p, where, v, "rgba")


def check_list(p, where, v, each):
    if not isinstance(v, list):
        return p.add(where, f"expected an array, got {type(v).__name__}")
    for i, x in enumerate(v):
        each(f"{where}[{i}]", x)


def check_entity(p, where, e):
    if not check_fields(p, where, e, ENTITY_FIELDS):
        return
    check_time(p, f"{where}.timestamp", e["timestamp"])
    check_time(p, f"{where}.lifetime", e["lifetime"], duration=True)
    for k in ("frame_id", "id"):
        if not isinstance(e[k], str):
            p.add(f"{where}.{k}", "not a string")
    if not isinstance(e["frame_locked"], bool):
        p.add(f"{where}.frame_locked", "not a boolean")

    def shaped(w, x):
        if check_fields(p, w, x, ["pose", "size", "color"]):
            check_pose(p, f"{w}.pose", x["pose"])
            check_vec(p, f"{w}.size", x["size"])
            check_color(p, f"{w}.color", x["color"])

    check_list(p, f"{where}.spheres", e["spheres"], shaped)
    check_list(p, f"{where}.cubes", e["cubes"], shaped)

    def line(w, x):
        fields = ["type", "pose", "thickness", "scale_invariant", "points", "color", "colors",
                  "indices"]
        if check_fields(p, w, x, fields):
            if x["type"] not in (0, 1, 2):
                p.add(f"{w}.type", f"not a LineType: {x['type']!r}")
            check_pose(p, f"{w}.pose", x["pose"])
            check_list(p, f"{w}.points", x["points"], lambda ww, pt: check_vec(p, ww, pt))
            check_color(p, f"{w}.color", x["color"])
            check_list(p, f"{w}.colors", x["colors"], lambda ww, c: check_color(p, ww, c))
            if len(x["colors"]) not in (0, len(x["points"])):
                p.add(f"{w}.colors", "must be empty or one per point")

    check_list(p, f"{where}.lines", e["lines"], line)

    def text(w, x):
        if check_fields(p, w, x, ["pose", "billboard", "font_size", "scale_invariant", "color",
                                  "text"]):
            check_pose(p, f"{w}.pose", x["pose"])
            if not isinstance(x["text"], str) or not isinstance(x["billboard"], bool):
                p.add(w, "text must be a string and billboard a boolean")

    check_list(p, f"{where}.texts", e["texts"], text)


def check_well_known(p, where, name, msg):
    if not check_fields(p, where, msg, FOXGLOVE_REQUIRED[name]):
        return
    if name == "foxglove.SceneUpdate":
        check_list(p, f"{where}.entities", msg["entities"], lambda w, e: check_entity(p, w, e))

        def deletion(w, d):
            if check_fields(p, w, d, ["timestamp", "type", "id"]):
                check_time(p, f"{w}.timestamp", d["timestamp"])
                if d["type"] not in (0, 1):
                    p.add(f"{w}.type", "not a SceneEntityDeletionType")

        check_list(p, f"{where}.deletions", msg["deletions"], deletion)
    elif name == "foxglove.FrameTransforms":
        def tf(w, t):
            fields = ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]
            if check_fields(p, w, t, fields):
                check_time(p, f"{w}.timestamp", t["timestamp"])
                check_vec(p, f"{w}.translation", t["translation"])
                check_vec(p, f"{w}.rotation", t["rotation"], "xyzw")

        check_list(p, f"{where}.transforms", msg["transforms"], tf)
    elif name == "foxglove.PosesInFrame":
        check_time(p, f"{where}.timestamp", msg["timestamp"])
        if not isinstance(msg["frame_id"], str):
            p.add(f"{where}.frame_id", "not a string")
        check_list(p, f"{where}.poses", msg["poses"], lambda w, x: check_pose(p, w, x))
    elif name == "foxglove.Log":
        check_time(p, f"{where}.timestamp", msg["timestamp"])
        if msg["level"] not in range(6):
            p.add(f"{where}.level", f"not a LogLevel: {msg['level']!r}")
        for k in ("message", "name", "file"):
            if not isinstance(msg[k], str):
                p.add(f"{where}.{k}", "not a string")
        if not is_int(msg["line"]) or msg["line"] < 0:
            p.add(f"{where}.line", "not a non-negative integer")


def expected_schema(topic):
    if topic == "/scene":
        return "foxglove.SceneUpdate"
    if topic == "/tf":
        return "foxglove.FrameTransforms"
    if topic == "/events":
        return "foxglove.Log"
    parts = topic.split("/")
    if len(parts) == 3 and parts[2] == "plan":
        return "foxglove.PosesInFrame"
    return None


def main(path):
    p = Problems()
    try:
        f = open(path, "rb")
    except OSError as e:
        print(f"cannot open {path}: {e}", file=sys.stderr)
        return 2
    with f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            print(f"{path} has no summary section", file=sys.stderr)
            return 2
        validators = {}
        for cid, ch in summary.channels.items():
            where = f"channel {ch.topic}"
            if ch.message_encoding != "json":
                p.add(where, f"message encoding {ch.message_encoding!r}, expected json")
            schema = summary.schemas.get(ch.schema_id)
            if ch.schema_id == 0 or schema is None:
                p.add(where, "has no schema")
                continue
            if schema.encoding != "jsonschema":
                p.add(where, f"schema encoding {schema.encoding!r}, expected jsonschema")
                continue
            want = expected_schema(ch.topic)
            if want is not None and schema.name != want:
                p.add(where, f"schema name {schema.name!r}, expected {want!r}")
            try:
                doc = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(doc)
                cls.check_schema(doc)
            except (ValueError, jsonschema.SchemaError) as e:
                p.add(where, f"invalid JSON Schema: {e}")
                continue
            if doc.get("type") != "object":
                p.add(where, "schema is not of type object")
            if schema.name in FOXGLOVE_REQUIRED:
                missing = set(FOXGLOVE_REQUIRED[schema.name]) - set(doc.get("required", []))
                if missing:
                    p.add(where, f"schema does not require {sorted(missing)}")
            validators[cid] = (cls(doc), schema.name)

        for name in FOXGLOVE_REQUIRED:
            if name not in {s.name for s in summary.schemas.values()}:
                p.add("file", f"no channel uses {name}")

        count = 0
        for schema, channel, message in reader.iter_messages():
            count += 1
            where = f"{channel.topic} @ {message.log_time}"
            if message.log_time != message.publish_time:
                p.add(where, "log_time != publish_time")
            try:
                msg = json.loads(message.data)
            except ValueError as e:
                p.add(where, f"not JSON: {e}")
                continue
            if channel.id not in validators:
                continue
            validator, name = validators[channel.id]
            for err in validator.iter_errors(msg):
                p.add(where, f"schema violation: {err.message}")
                break
            ts = msg.get("timestamp") if isinstance(msg, dict) else None
            if isinstance(ts, dict) and is_int(ts.get("sec")) and is_int(ts.get("nsec")):
                # Same clock as the log time (the run clock), not e.g. Unix time.
                if abs(ts["sec"] * 1_000_000_000 + ts["nsec"] - message.log_time) > 1e9:
                    p.add(where, f"timestamp {ts} is not on the log-time clock")
            if name in FOXGLOVE_REQUIRED:
                check_well_known(p, where, name, msg)

        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        run = metadata.get("cfswarm.run")
        if run is None:
            p.add("file", "no cfswarm.run metadata")
        else:
            for k in ("software_version", "profile", "start_utc", "mode", "solver", "drones"):
                if k not in run:
                    p.add("cfswarm.run", f"missing {k}")
        if not any(a.media_type == "application/toml" for a in reader.iter_attachments()):
            p.add("file", "no profile attachment (application/toml)")

    if p.items:
        for item in p.items[:25]:
            print(item)
        print(f"{len(p.items)} problems in {count} messages")
        return 1
    print(f"OK: {count} messages on {len(summary.channels)} channels checked")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
