"""Fuzzed files (hypothesis), issue 43: session logs and weights bundles. Every read returns a checked result
or raises the reader's documented error (``SessionLogError``, ``BundleError``), never another exception: a
400-digit integer, a ``type`` that is a list, a bundle whose hashes match but whose fields are of the wrong
type. Numpy only (the core install)."""

from __future__ import annotations

import io
import json
import math
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smartposer.runtime_ref import SmartPoserRuntime
from smartposer.runtime_ref import session_log as sl
from smartposer.runtime_ref.bundle import DEFAULT_BUNDLE, load_bundle, weights_digest
from smartposer.runtime_ref.checks import as_real
from smartposer.runtime_ref.errors import BundleError, SessionLogError

CASES = {"session_log": 0, "bundle": 0}
Q = [0.0, 0.0, 0.0, 1.0]
BIG = [10**309, -(10**400), 10**4000, 2**1024]  # beyond float64: float() overflows
JSON_LEAF = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.sampled_from(BIG),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=8),
)
JSON_VALUE = st.recursive(
    JSON_LEAF, lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=4), c, max_size=3), max_leaves=8
)


def test_as_real_is_the_one_rule_for_a_number():
    assert as_real(3) == 3.0 and as_real(np.float32(0.5)) == 0.5 and as_real(np.int64(7)) == 7.0
    for bad in (True, np.bool_(False), "1", None, [1.0], 1j, math.nan, math.inf, *BIG):
        assert as_real(bad) is None, bad


def _header(**changes) -> dict:
    head = json.loads(json.dumps(sl.session_header(1.7, recorder="fuzz")))
    head.update(changes)
    return head


def _sample(kind: str, k: int) -> dict:
    if kind == "uwb":
        return {"type": "uwb", "t": 0.04 * k, "d": 0.5, "phase": "live", "rx": 0.04 * k + 0.01}
    return {"type": kind, "t": 0.04 * k, "q": Q, "a": [0.0, 0.0, 1.0], "phase": "still", "rx": 0.04 * k + 0.01}


def _log_bytes(header: dict, samples: list[dict], end: dict | None) -> bytes:
    lines = [json.dumps(header, separators=(",", ":"))] + [json.dumps(s, separators=(",", ":")) for s in samples]
    if end is not None:
        lines.append(json.dumps(end))
    return ("\n".join(lines) + "\n").encode()


@pytest.mark.parametrize("field", ["t", "rx", "d", "q", "a", "type", "phase"])
@pytest.mark.parametrize("value", [10**309, -(10**400), ["phone"], {"k": "v"}])
def test_a_sample_field_beyond_float64_or_of_the_wrong_type_is_a_dropped_line(tmp_path, field, value):
    """`import` ended in OverflowError (an integer over 308 digits) or TypeError (a list `type`) tracebacks."""
    kind = "uwb" if field == "d" else "phone"
    bad = _sample(kind, 5)
    if field in ("q", "a"):
        bad[field] = [value] + bad[field][1:]
    else:
        bad[field] = value
    path = tmp_path / "s.jsonl"
    good = [_sample(k, n) for n in range(4) for k in ("phone", "watch", "uwb")]
    path.write_bytes(_log_bytes(_header(), good + [bad], {"type": "end", "samples": 13, "over_limit": 0}))
    log = sl.read_session_log(path)
    assert log.samples == 12 and sum(log.dropped.values()) == 1 and log.complete, log.dropped


@pytest.mark.parametrize("span", [10**309, -(10**400), [1.7], "1.7", True])
def test_a_header_arm_span_beyond_float64_is_a_session_log_error(tmp_path, span):
    path = tmp_path / "s.jsonl"
    path.write_bytes(_log_bytes(_header(arm_span=span), [], {"type": "end"}))
    with pytest.raises(SessionLogError, match="line 1: .*arm_span"):
        sl.read_session_log(path)


def test_the_end_lines_over_limit_is_read(tmp_path):
    path = tmp_path / "s.jsonl"
    path.write_bytes(_log_bytes(_header(), [_sample("phone", 0)], {"type": "end", "samples": 1, "over_limit": 42}))
    assert sl.read_session_log(path).over_limit == 42
    path.write_bytes(_log_bytes(_header(), [_sample("phone", 0)], {"type": "end", "over_limit": 10**400}))
    log = sl.read_session_log(path)
    assert not log.complete and log.over_limit == 0 and "over_limit" in log.first_bad


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_fuzzed_session_logs_read_or_raise_session_log_errors(tmp_path, data):
    header = _header()
    if data.draw(st.booleans()):
        header[data.draw(st.sampled_from(["version", "arm_span", "start_time", "upper_arm", "wearer", "format"]))] = (
            data.draw(JSON_VALUE)
        )
    samples = []
    for k in range(data.draw(st.integers(0, 8))):
        s = _sample(data.draw(st.sampled_from(["phone", "watch", "uwb"])), k)
        for _ in range(data.draw(st.integers(0, 2))):
            key = data.draw(st.sampled_from(["t", "rx", "d", "q", "a", "type", "phase", "extra"]))
            s[key] = data.draw(JSON_VALUE)
        samples.append(s if data.draw(st.integers(0, 9)) else data.draw(JSON_VALUE))
    end = data.draw(st.sampled_from([None, {"type": "end"}, {"type": "end", "over_limit": data.draw(JSON_VALUE)}]))
    path = tmp_path / "fuzz.jsonl"
    raw = _log_bytes(header, samples, end)
    if data.draw(st.integers(0, 4)) == 0:  # cut anywhere
        raw = raw[: data.draw(st.integers(0, len(raw)))]
    path.write_bytes(raw)
    CASES["session_log"] += 1
    try:
        log = sl.read_session_log(path)
    except SessionLogError:
        return
    for stream in (log.phone, log.watch, log.uwb):
        assert np.isfinite(stream.t).all() and np.isfinite(stream.rx).all()
    assert log.samples + sum(log.dropped.values()) <= log.lines and log.over_limit >= 0


# -- weights bundles ------------------------------------------------------------------------------------------
def _default_fields() -> dict[str, np.ndarray]:
    with np.load(DEFAULT_BUNDLE, allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def _write_bundle(path, fields: dict[str, np.ndarray], digest: bool = True) -> None:
    """A bundle as an attacker writes one: any fields, and (``digest``) a weights digest that matches them, as
    a manifest's sha256 would match the whole file."""
    fields = dict(fields)
    if digest:
        arrays = {k: v for k, v in fields.items() if not k.startswith("__")}
        fields["__weights_digest__"] = np.array(weights_digest(arrays))
    buf = io.BytesIO()
    np.savez(buf, **fields)
    path.write_bytes(buf.getvalue())


CRAFTED = {
    "version_text": {"__format_version__": np.array("one")},
    "version_float": {"__format_version__": np.array(1.0)},
    "version_list": {"__format_version__": np.array([1, 1])},
    "version_huge": {"__format_version__": np.array(2**63 - 1)},
    "format_list": {"__format__": np.array(["smartposer-weights", "x"])},
    "config_deep": {"__config__": np.array("[" * 5000 + "]" * 5000)},
    "config_deep_dict": {"__config__": np.array('{"a":' * 3000 + "1" + "}" * 3000)},
    "config_bigint": {"__config__": np.array('{"corrector_hidden": ' + "9" * 5000 + "}")},
    "config_number": {"__config__": np.array(3.0)},
    "config_list": {"__config__": np.array("[1, 2]")},
    "source_number": {"__source_sha256__": np.array(7)},
}


@pytest.mark.parametrize("case", sorted(CRAFTED) + ["complex", "int", "fp16", "text"])
def test_crafted_bundles_are_bundle_errors(tmp_path, case):
    """`validate` exited 70 and `from_bundle` raised raw ValueError/TypeError/RecursionError on a weights.npz
    whose digest matches; complex, integer and fp16 weights were accepted."""
    fields = _default_fields()
    name = next(k for k in fields if not k.startswith("__"))
    if case in CRAFTED:
        fields.update(CRAFTED[case])
    else:
        dtype = {"complex": np.complex64, "int": np.int32, "fp16": np.float16, "text": np.str_}[case]
        fields[name] = fields[name].astype(dtype)
    path = tmp_path / "weights.npz"
    _write_bundle(path, fields)
    with pytest.raises(BundleError) as exc:
        SmartPoserRuntime.from_bundle(path)
    assert str(path) in str(exc.value) and len(str(exc.value)) < 600


def test_the_default_bundle_still_loads(tmp_path):
    path = tmp_path / "weights.npz"
    _write_bundle(path, _default_fields())
    assert load_bundle(path).config == load_bundle(DEFAULT_BUNDLE).config


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_fuzzed_bundles_load_or_raise_bundle_errors(tmp_path, data):
    fields = _default_fields()
    names = sorted(fields)
    for _ in range(data.draw(st.integers(1, 3))):
        key = data.draw(st.sampled_from(names))
        how = data.draw(st.sampled_from(["dtype", "shape", "value", "text", "drop", "json"]))
        if how == "drop":
            fields.pop(key, None)
        elif how == "dtype" and key in fields:
            kind = data.draw(st.sampled_from([np.float16, np.float64, np.int8, np.uint64, np.complex128, np.bool_]))
            fields[key] = np.asarray(fields[key]).astype(kind) if fields[key].dtype.kind != "U" else fields[key]
        elif how == "shape" and key in fields:
            fields[key] = np.resize(fields[key], data.draw(st.sampled_from([(0,), (1,), (2, 2), ()])))
        elif how == "value" and key in fields and fields[key].dtype.kind == "f" and fields[key].size:
            flat = fields[key].astype(np.float64).ravel()
            flat[data.draw(st.integers(0, flat.size - 1))] = data.draw(st.sampled_from([np.nan, np.inf, 1e300]))
            with np.errstate(over="ignore"):  # 1e300 in a float32 weight: inf, as an attacker would write it
                fields[key] = flat.reshape(fields[key].shape).astype(fields[key].dtype)
        elif how == "text":
            fields[key] = np.array(data.draw(st.text(max_size=40)))
        elif how == "json":
            fields[key] = np.array(json.dumps(data.draw(JSON_VALUE)))
    path = tmp_path / "fuzz.npz"
    _write_bundle(path, fields, digest=data.draw(st.booleans()))
    CASES["bundle"] += 1
    try:
        bundle = load_bundle(path)
    except BundleError:
        return
    assert all(a.dtype in (np.float32, np.float64) and np.isfinite(a).all() for a in bundle.arrays.values())


def test_a_truncated_bundle_is_a_bundle_error(tmp_path):
    path = tmp_path / "weights.npz"
    _write_bundle(path, _default_fields())
    raw = path.read_bytes()
    for cut in (10, len(raw) // 2, len(raw) - 30):
        path.write_bytes(raw[:cut])
        with pytest.raises(BundleError):
            load_bundle(path)
    assert zipfile.is_zipfile(io.BytesIO(raw))


def test_report_file_cases_tried():
    print(f"file fuzz cases tried: {CASES}")
    assert CASES["session_log"] >= 100 and CASES["bundle"] >= 50
