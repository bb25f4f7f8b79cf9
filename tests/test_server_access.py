"""Foreign web pages cannot drive the studio: token, Origin and Host are checked on a real server."""

from __future__ import annotations

import http.client
from collections.abc import Iterator

import pytest
import websockets.exceptions
from viser_client import HeadlessClient

from studio.cli import main
from studio.design import FIELD_SPECS
from studio.server.access import AccessError, AccessPolicy
from studio.server.app import StudioApp
from studio.server.panels import panel_label


@pytest.fixture(scope="module")
def app(tmp_path_factory) -> Iterator[StudioApp]:
    a = StudioApp(port=0, designs_dir=tmp_path_factory.mktemp("designs"))
    yield a
    a.stop()


def _own_origin(app: StudioApp) -> str:
    return f"http://127.0.0.1:{app.port}"


def _refused_status(app: StudioApp, **kwargs) -> int:
    with pytest.raises(ConnectionError) as info:
        HeadlessClient(app.port, timeout=30, **kwargs).close()
    cause = info.value.__cause__
    assert isinstance(cause, websockets.exceptions.InvalidStatus), repr(cause)
    assert app.tabs == {}, "a refused connection got a studio tab"
    return cause.response.status_code


def _get(app: StudioApp, path: str, headers: dict[str, str] | None = None) -> http.client.HTTPResponse:
    conn = http.client.HTTPConnection("127.0.0.1", app.port, timeout=30)
    conn.request("GET", path, headers=headers or {})
    response = conn.getresponse()
    response.read()
    conn.close()
    return response


def test_a_websocket_from_a_foreign_origin_is_refused_even_with_the_token(app):
    assert _refused_status(app, token=app.token, origin="http://attacker.example") == 403
    assert _refused_status(app, token=app.token, origin="null") == 403
    # the studio's host but another port is another origin (another local web app)
    assert _refused_status(app, token=app.token, origin=f"http://127.0.0.1:{app.port + 1}") == 403


def test_a_websocket_without_the_token_or_with_a_wrong_one_is_refused(app):
    assert _refused_status(app, origin=_own_origin(app)) == 403
    assert _refused_status(app, origin=_own_origin(app), token="x" * len(app.token)) == 403
    assert _refused_status(app, cookie=f"gripper_studio_token_{app.port}=wrong") == 403
    # the right token under another port's cookie name belongs to another studio
    assert _refused_status(app, cookie=f"gripper_studio_token_{app.port + 1}={app.token}") == 403


def test_a_websocket_under_a_rebound_host_name_is_refused(app):
    # DNS rebinding: attacker.example resolves to 127.0.0.1, so the page is same-origin with itself
    rebound = f"http://attacker.example:{app.port}"
    assert _refused_status(app, token=app.token, origin=rebound, host_name="attacker.example") == 403


def test_the_page_request_with_the_token_sets_the_cookie_its_websocket_then_shows(app):
    assert _get(app, "/").status == 403
    assert _get(app, "/?token=wrong").status == 403
    assert _get(app, f"/?token={app.token}", {"Host": "attacker.example"}).status == 403
    page = _get(app, f"/?token={app.token}")
    assert page.status == 200
    cookie = page.getheader("Set-Cookie") or ""
    assert cookie.startswith(f"gripper_studio_token_{app.port}={app.token};")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    assert _get(app, "/", {"Cookie": cookie.split(";")[0]}).status == 200
    client = HeadlessClient(app.port, origin=_own_origin(app), cookie=cookie.split(";")[0])
    try:
        tab = app.wait_for_tabs(1)[0]
        assert client.gui(panel_label(FIELD_SPECS["proximal_length_mm"]))
        assert tab.client.client_id in app.tabs
    finally:
        client.close()


def test_a_bind_beyond_loopback_needs_a_token(tmp_path, capsys):
    with pytest.raises(AccessError, match="needs a token"):
        StudioApp(host="0.0.0.0", port=0, designs_dir=tmp_path, token=False)
    assert main(["serve", "--host", "0.0.0.0", "--port", "0", "--no-token", "--designs-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "needs a token" in err
    assert AccessPolicy.for_bind("0.0.0.0").token is not None
    assert AccessPolicy.for_bind("127.0.0.1", token=False).token is None


def test_a_short_token_is_refused():
    with pytest.raises(AccessError, match="at least 16"):
        AccessPolicy.for_bind("127.0.0.1", token="short")


def test_the_policy_refuses_foreign_origins_and_hosts_and_accepts_its_own_page():
    policy = AccessPolicy.for_bind("127.0.0.1", token="t" * 20)
    ok = {"Host": "localhost:8080", "Origin": "http://localhost:8080"}
    assert policy.refusal(ok, "/?token=" + "t" * 20, 8080) is None
    assert policy.refusal(ok, "/", 8080) is not None
    assert policy.refusal({**ok, "Cookie": "a=b; gripper_studio_token_8080=" + "t" * 20}, "/", 8080) is None
    assert "Origin" in policy.refusal({**ok, "Origin": "https://evil.example"}, "/?token=" + "t" * 20, 8080)
    assert "Host" in policy.refusal({"Host": "evil.example:8080"}, "/?token=" + "t" * 20, 8080)
    assert "Host" in policy.refusal({}, "/", 8080)
    named = AccessPolicy.for_bind("127.0.0.1", token=False, allowed_hosts=("studio.lan",))
    assert named.refusal({"Host": "studio.lan:8080", "Origin": "http://studio.lan:8080"}, "/", 8080) is None
    assert named.refusal({"Host": "[::1]:8080"}, "/", 8080) is None
