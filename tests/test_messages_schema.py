"""The JSON Schemas the recorder gives each msgpack channel come from the Structs and describe
every field: an independent validator (ajv, JSON Schema 2020-12, strict mode, under node) takes
every sample message and refuses payloads the decoders refuse."""

from __future__ import annotations

import json
import subprocess

import pytest

from swarm import messages as m
from tests.helpers.messages import GOOD, samples
from tests.helpers.npm import NODE_DIR, npm_ready

CHECK = r"""
const Ajv2020 = require("ajv/dist/2020").default;
const cases = JSON.parse(require("fs").readFileSync(0, "utf8"));
const ajv = new Ajv2020({ strict: true, strictTypes: false, allErrors: false });
const out = cases.map(({ schema, good, bad }) => {
  const validate = ajv.compile(schema);
  return {
    good: good.map((x) => (validate(x) ? null : ajv.errorsText(validate.errors))),
    bad: bad.map((x) => validate(x)),
  };
});
process.stdout.write(JSON.stringify(out));
"""


def _untyped(node, path="$"):
    """Paths in a schema where a value may be anything (`{}`)."""
    if isinstance(node, dict):
        if node == {}:
            yield path
        for k, v in node.items():
            if k in ("properties", "$defs"):
                for name, sub in v.items():
                    yield from _untyped(sub, f"{path}.{name}")
            elif isinstance(v, dict | list) and k not in ("enum", "default", "required"):
                yield from _untyped(v, f"{path}/{k}")
    elif isinstance(node, list):
        for i, e in enumerate(node):
            yield from _untyped(e, f"{path}[{i}]")


@pytest.mark.parametrize("cls", [cls for _, cls in m.FAMILIES], ids=lambda c: c.__name__)
def test_every_field_is_described(cls):
    s = m.json_schema(cls)
    json.dumps(s, allow_nan=False)
    assert s["title"] == cls.__name__ and s["description"]
    props = s["properties"]
    assert props["v"] == {"enum": [m.SCHEMA_VERSION]} and s["required"][0] == "v"
    fields = [f for f in cls.__struct_fields__ if not (cls is m.Event and f == "info")]
    assert list(props) == ["v", *fields]
    assert not list(_untyped(s)), list(_untyped(s))
    for name, p in props.items():
        assert set(p) & {"type", "anyOf", "enum"}, (cls.__name__, name, p)
    assert s["additionalProperties"] is False or cls is m.Event


def test_an_independent_validator_agrees():
    if (why := npm_ready(NODE_DIR, "ajv")) is not None:
        pytest.skip(f"no ajv: {why}")
    by_type: dict[type, list] = {}
    for msg in samples(m):
        by_type.setdefault(type(msg), []).append(m.unpack(msg.to_wire()))
    cases = []
    for cls, good in by_type.items():
        g = GOOD[cls]
        first = cls.__struct_fields__[0]  # a required field in every type
        bad = [{**g, "v": 2}, {**g, "extra": [1] if cls is m.Event else 1},
               {k: v for k, v in g.items() if k != first}, {**g, first: [1]}, [g]]
        for b in bad[:4]:
            with pytest.raises(m.DecodeError):
                cls.from_dict(b)
        cases.append({"schema": m.json_schema(cls), "good": good, "bad": bad})
    truth = GOOD[m.Truth]
    cases.append({"schema": m.json_schema(m.Truth), "good": [truth],
                  "bad": [{**truth, "robots": {"x": [0.0] * 4}}, {**truth, "robots": {"1": [0.0] * 3}},
                          {**truth, "t": "1"}]})
    r = subprocess.run(["node", "-e", CHECK], cwd=NODE_DIR, input=json.dumps(cases, allow_nan=False),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    for case, verdict in zip(cases, json.loads(r.stdout), strict=True):
        assert verdict["good"] == [None] * len(case["good"]), (case["schema"]["title"], verdict)
        assert not any(verdict["bad"]), (case["schema"]["title"], verdict)
