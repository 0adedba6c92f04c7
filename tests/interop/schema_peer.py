"""Reference peer that knows the planner only through the committed JSON Schemas.

    python schema_peer.py PYDIR SCHEMAS_DIR

PYDIR holds lcm-gen Python of the project's .lcm files (lcm_gen_python.py fingerprints PYDIR ...).
The peer builds a plan request for iiwa14 by hand from plan_request.schema.json (no Rust code,
no project Python), validates it with `jsonschema`, sends it as apprentice.plan_request_t on
PLAN_REQUEST, waits for the apprentice.plan_t answering its request id on PLAN, and validates the
answer's report_json against plan_report.schema.json. Then it sends the same request with the
quaternion written as an array, which the schema refuses, and reports the planner's error reply.
Prints one JSON object.

Run only inside a private network namespace (tools/netns-run): it imports the lcm module.
"""
import json
import os
import sys
import time

import jsonschema
import lcm

pydir, schemas = sys.argv[1], sys.argv[2]
sys.path.insert(0, pydir)
from apprentice.plan_request_t import plan_request_t  # noqa: E402
from apprentice.plan_t import plan_t  # noqa: E402
from apprentice.error_reply_t import error_reply_t  # noqa: E402


def schema(name):
    with open(os.path.join(schemas, f"{name}.schema.json")) as f:
        return json.load(f)


request_schema = schema("plan_request")
report_schema = schema("plan_report")
validator = jsonschema.Draft202012Validator

# What the schema says a request is: a full start configuration and effector goals whose frames
# are resolved (kind "world" or "fixed"), each with constraints in that frame.
# The flange 0.65 m out, 0.29 m up, pointing down (iiwa_link_ee's x axis is its approach axis).
target = {"position": [0.65, 0.2, 0.29], "orientation": {"w": 0.7136, "x": -0.1034, "y": 0.6845, "z": 0.1078}}
request = {
    "robot": "iiwa14",
    "start": [0.0, 0.6, 0.0, -1.6, 0.0, 0.95, 0.0],
    "num_knots": 4,
    "effectors": [{
        "role": "flange",
        "ee_frame": "iiwa_link_ee",
        "goal": {"frame": {"kind": "world"}},
        "constraints": [{
            "type": "pose_target",
            "pose": target,
            "position_tolerance_m": 0.002,
            "orientation_tolerance_rad": 0.02,
        }],
        "nominal_world": target,
        "gripper": "open",
        "hold": False,
    }],
}
validator(request_schema).validate(request)

bad = json.loads(json.dumps(request))
bad["effectors"][0]["constraints"][0]["pose"]["orientation"] = [0.7136, -0.1034, 0.6845, 0.1078]
schema_refuses_array = not validator(request_schema).is_valid(bad)

lc = lcm.LCM()
answers = {}


def on_plan(channel, data):
    m = plan_t.decode(data)
    answers[m.request_id] = ("plan", m)


def on_error(channel, data):
    m = error_reply_t.decode(data)
    answers[m.request_id] = ("error", m)


lc.subscribe("PLAN", on_plan)
lc.subscribe("ERROR_REPLY", on_error)


def ask(request_id, body):
    msg = plan_request_t()
    msg.header.utime = int(time.time() * 1e6)
    msg.header.request_id = request_id
    msg.header.sender = "schema-peer"
    msg.header.timeout_us = 10_000_000
    msg.robot = "iiwa14"
    msg.request_json = json.dumps(body)
    deadline = time.time() + 20
    next_send = 0.0
    while request_id not in answers and time.time() < deadline:
        # The planner may still be starting: re-send until it answers (same id, same request).
        if time.time() >= next_send:
            lc.publish("PLAN_REQUEST", msg.encode())
            next_send = time.time() + 1.0
        lc.handle_timeout(100)
    return answers.get(request_id)


out = {"schema_refuses_array": schema_refuses_array}
kind, plan = ask("schema-peer-1", request)
out["answer"] = kind
if kind == "plan":
    report = json.loads(plan.report_json)
    errors = sorted(e.message for e in validator(report_schema).iter_errors(report))
    out.update({
        "status": plan.status,
        "status_kind": report["status"]["kind"],
        "knots": plan.num_knots,
        "joints": plan.num_joints,
        "report_errors": errors,
        "max_position_m": plan.max_position_m,
    })
kind, err = ask("schema-peer-2", bad)
out["bad_answer"] = kind
if kind == "error":
    out["bad_message"] = err.message
print(json.dumps(out))
