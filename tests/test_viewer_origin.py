"""Only the viewer's own page can drive it: a real WebSocket client (``websockets``) against the real viser server
on 127.0.0.1, claiming one page or another in ``Origin`` as a browser does. Before, a script connecting with
``Origin: http://evil.example`` pressed Start, Stop and Discard and so deleted the episode file."""

from __future__ import annotations

import pytest
import viser
import websockets.asyncio.server
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from t2r_toolkit.errors import T2RError
from t2r_toolkit.viewer import OriginCheck, checked_handshakes, serve

PROTOCOL = f"viser-v{viser.__version__}"
"""The subprotocol viser's page asks for."""


@pytest.fixture(scope="module")
def server():
    server = serve(port=0)
    yield server
    server.stop()


def _connect(server, origin: str | None):
    kw = {} if origin is None else {"origin": origin}
    return connect(f"ws://127.0.0.1:{server.get_port()}", subprotocols=[PROTOCOL], open_timeout=10, **kw)


@pytest.mark.parametrize("page", ["http://127.0.0.1:{port}", "http://localhost:{port}", "http://[::1]:{port}"])
def test_the_viewers_own_page_connects_and_gets_the_scene(server, page):
    with _connect(server, page.format(port=server.get_port())) as ws:
        assert ws.subprotocol == PROTOCOL
        assert isinstance(ws.recv(timeout=10), bytes)  # the scene and the panel, as the page would draw them


@pytest.mark.parametrize("page", [
    "http://evil.example",                # any web site open in the same browser
    "http://evil.example:{port}",         # a DNS name that points here (DNS rebinding)
    "http://127.0.0.1:{other}",           # another server's page on this machine
    "https://127.0.0.1:{other}",
    "null",                               # a sandboxed frame or a file:// page
    "file://",
    None,                                 # not a browser page at all
])
def test_any_other_page_is_refused_before_the_handshake(server, page, caplog):
    origin = None if page is None else page.format(port=server.get_port(), other=server.get_port() + 1)
    with caplog.at_level("WARNING", logger="t2r_toolkit.viewer"), pytest.raises(InvalidStatus) as refused:
        _connect(server, origin)
    assert refused.value.response.status_code == 403
    assert b"own page only" in refused.value.response.body
    assert "refused a connection from" in caplog.text and "only the viewer's own page may connect" in caplog.text


def test_the_page_itself_is_served_to_anyone(server):
    import urllib.request

    request = urllib.request.Request(f"http://127.0.0.1:{server.get_port()}/", headers={"Origin": "http://evil.example"})
    with urllib.request.urlopen(request, timeout=10) as response:
        assert response.status == 200 and b"<html" in response.read().lower()


def test_pages_of_this_machine_reached_by_address_are_allowed():
    """When the viewer listens beyond loopback, the page was opened at the machine's address: the connection's
    local address is that address too. A page elsewhere, on the same port, is still refused."""
    check = OriginCheck("0.0.0.0")
    assert check.allows("http://192.168.1.20:8080", ("192.168.1.20", 8080))
    assert check.allows("http://192.168.1.20:8080", ("::ffff:192.168.1.20", 8080, 0, 0))
    assert not check.allows("http://192.168.1.99:8080", ("192.168.1.20", 8080))
    assert not check.allows("http://192.168.1.20:8081", ("192.168.1.20", 8080))
    loopback = OriginCheck("127.0.0.1")
    assert not loopback.allows("http://192.168.1.20:8080", ("127.0.0.1", 8080))
    assert not loopback.allows("http://my-laptop:8080", ("127.0.0.1", 8080))


def test_the_hook_fails_loudly_when_viser_stops_using_it():
    """What a viser upgrade that no longer starts its server through websockets' ``serve`` would do: `serve`
    must refuse to run a viewer it cannot protect, and websockets' own ``serve`` is left as it was."""
    before = websockets.asyncio.server.serve
    with pytest.raises(T2RError, match="cannot refuse other pages' connections"), \
            checked_handshakes(lambda connection, request: None):
        pass  # no server started here
    assert websockets.asyncio.server.serve is before
