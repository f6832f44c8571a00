"""Bad input straight from the wire (a raw websocket client, not the page): values outside a
control's bounds, the wrong type, NaN, infinities, a huge duration, oversized and malformed
messages. Each is clamped or refused (Bokeh's ERROR reply, or the dashboard's alert naming
the control and its range); the server stays up; no traceback reaches the client; the
session then still computes.
"""

from __future__ import annotations

import asyncio
import html
import json

import pytest
from support.client import BokehClient, ProtocolError, json_number, run
from support.server import ONE_PROCESS, ServerProcess

from inscore.fields import FIELDS

LAB_STEPS = "10,001 steps"  # the status line of the lab scenario (duration 100 s, h 0.01 s)


@pytest.fixture(scope="module")
def server():
    with ServerProcess(*ONE_PROCESS) as s:  # a session's messages reach only its worker
        yield s


async def _valid_change_works(c: BokehClient) -> str:
    """A good change still brings data; the page's status line after it."""
    await c.change_and_wait_data("r1", 1e-4 if c.field("r1") != 1e-4 else 1e-3, timeout=30)
    status = [html.unescape(str(m.attributes.get("text"))) for m in c.models.values()
              if "aiding epochs" in str(m.attributes.get("text"))]
    assert len(status) == 1, status
    return status[0]


# (field, raw value on the wire, words of the dashboard's alert)
ALERT_CASES = [
    ("duration", 5000.0, ["duration (s)", "not allowed", "between 1 and 1000"]),
    ("duration", 1e300, ["duration (s)", "not allowed"]),
    ("duration", json_number(float("inf")), ["duration (s)", "not allowed"]),
    ("duration", json_number(float("nan")), ["duration (s)", "not allowed"]),
    ("duration", -1.0, ["duration (s)", "not allowed"]),
    ("r1", 1e50, ["r1", "not allowed"]),
    ("h", json_number(float("nan")), ["h (s)", "not allowed"]),
    ("seed", -5, ["seed", "not allowed"]),
    ("outage_window", [60.0, 40.0], ["outage window", "not allowed"]),
]
# Values of the wrong type for the Bokeh property: Bokeh refuses them (ERROR reply).
BOKEH_CASES = [
    ("duration", "abc"),
    ("duration", [1, 2, 3]),
    ("duration", {"type": "object", "name": "Slider", "id": "p-evil"}),
    ("seed", "1; DROP TABLE"),
]
# Values Bokeh takes but Panel's component refuses before the dashboard sees them (its param
# validation raises and is logged on the server; the client gets OK).
PANEL_CASES = [
    ("seed", 2.5),
    ("mode", 42),
    ("mode", "evil"),
    ("profile", "../../etc/passwd"),
]


def _ids(cases):
    return [f"{c[0]}={json.dumps(c[1])[:24]}" for c in cases]


async def _send_bad(server: ServerProcess, name: str, raw) -> dict:
    """Open a session, patch field ``name`` with ``raw``, then make a good change."""
    async with BokehClient(server.url) as c:
        await c.pull()
        before = c.field(name)
        msgid, n = await c.patch(c.sidebar().id, {name: raw})  # (the client's copy keeps ``before``)
        reply = await c.reply_to(msgid, n)
        await asyncio.sleep(0.6)  # the dashboard's alert
        alerts = c.alerts_since(n)
        synced = c.field(name)
        status = await _valid_change_works(c)
        c.check_no_traceback()
        return {"reply": reply, "alerts": alerts, "before": before, "synced": synced, "status": status}


@pytest.mark.parametrize("name, raw, words", ALERT_CASES, ids=_ids(ALERT_CASES))
def test_out_of_range_value_gets_the_alert_and_is_set_back(server, name, raw, words):
    r = run(_send_bad(server, name, raw), 90)
    assert server.alive()
    assert r["reply"].msgtype == "OK", r["reply"].content
    assert r["alerts"], f"no alert for {name} = {raw!r}"
    assert all(w in r["alerts"][-1] for w in words), r["alerts"]
    assert r["synced"] == r["before"], f"{name}: the control shows {r['synced']!r}, not {r['before']!r}"
    assert LAB_STEPS in r["status"], f"the refused value changed the run: {r['status']}"


@pytest.mark.parametrize("name, raw", BOKEH_CASES, ids=_ids(BOKEH_CASES))
def test_wrong_type_is_refused_by_bokeh_in_one_sentence(server, name, raw):
    r = run(_send_bad(server, name, raw), 90)
    assert server.alive()
    assert r["reply"].msgtype == "ERROR", r["reply"].content
    assert r["reply"].content.get("traceback") is None
    assert r["reply"].content["text"].startswith("The server refused this change")
    assert LAB_STEPS in r["status"]


@pytest.mark.parametrize("name, raw", PANEL_CASES, ids=_ids(PANEL_CASES))
def test_value_panel_refuses_is_not_applied_and_the_session_goes_on(server, name, raw):
    r = run(_send_bad(server, name, raw), 90)
    assert server.alive()
    assert r["reply"].msgtype in ("OK", "ERROR")
    assert LAB_STEPS in r["status"] and "seed 0" in r["status"] and "mode direct" in r["status"]


@pytest.mark.parametrize("name, raw", PANEL_CASES, ids=_ids(PANEL_CASES))
def test_value_panel_refuses_gets_the_alert(server, name, raw):
    """Panel's component refuses the value in its own validation; the dashboard's exception
    handler turns that into the page's alert (naming the control) and puts the control back."""
    r = run(_send_bad(server, name, raw), 90)
    assert r["alerts"], f"no alert for {name} = {raw!r}"
    assert f"{FIELDS[name].label} = " in r["alerts"][-1] and "Traceback" not in r["alerts"][-1]
    assert r["synced"] == r["before"], f"{name}: the control shows {r['synced']!r}, not {r['before']!r}"


def test_unknown_model_and_malformed_messages_leave_the_server_up(server):
    async def go():
        results = {}
        async with BokehClient(server.url) as c:
            await c.pull()
            msgid, n = await c.patch("p-no-such-model", {"value": 1})
            results["unknown model"] = (await c.reply_to(msgid, n)).msgtype
            n = len(c.messages)
            msgid = await c.send("NO-SUCH-TYPE", {})
            try:
                results["unknown type"] = (await c.reply_to(msgid, n, timeout=5)).msgtype
            except (ProtocolError, TimeoutError):
                results["unknown type"] = "closed" if c.closed_reason else "no answer"
            c.check_no_traceback()
        # A malformed frame: the server closes this connection, nothing more.
        c2 = BokehClient(server.url)
        await c2.connect()
        for _ in range(3):  # header, metadata, content: none of them JSON
            await c2.ws.send("this is not json")
        try:
            await asyncio.wait_for(c2.ws.wait_closed(), 10)
            results["malformed"] = f"closed {c2.ws.close_code}"
        except TimeoutError:
            results["malformed"] = "open"
        await c2.close()
        c2.check_no_traceback()
        # And a new session still computes.
        async with BokehClient(server.url) as c3:
            await c3.pull()
            results["after"] = await _valid_change_works(c3)
        return results

    results = run(go(), 90)
    print("\nunknown model:", results["unknown model"], "/ unknown message type:", results["unknown type"])
    assert results["unknown model"] in ("OK", "ERROR")
    assert results["unknown type"] in ("ERROR", "closed")
    print("malformed frames:", results["malformed"])
    assert results["malformed"].startswith("closed")
    assert server.alive()


def test_a_message_over_the_size_limit_closes_only_that_connection(server):
    async def go():
        c = BokehClient(server.url)
        await c.connect()
        await c.pull()
        big = "x" * (512 * 1024)  # the server's limit is 256 KiB
        await c.ws.send(json.dumps({"msgid": "big", "msgtype": "PATCH-DOC"}))
        await c.ws.send("{}")
        await c.ws.send(json.dumps({"events": [{"kind": "ModelChanged", "model": {"id": "x"},
                                                "attr": "value", "new": big}]}))
        code = None
        try:
            await asyncio.wait_for(c.ws.wait_closed(), 15)
            code = c.ws.close_code
        finally:
            await c.close()
        async with BokehClient(server.url) as c2:
            await c2.pull()
            await _valid_change_works(c2)
        return code

    code = run(go(), 90)
    assert code == 1009  # "message too big"
    assert server.alive()
