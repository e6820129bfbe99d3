"""Serving the design page: ``edrm app`` on a local port, with every script and style served by the app itself.

Panel (on a Bokeh server) was chosen because its widgets, Bokeh plots and file download work from Python
alone, it serves its own JavaScript and CSS (no CDN), and a change reaches the browser as a patch over one
websocket, so the page redraws the plots without reloading.
"""

from __future__ import annotations

import socket
from collections.abc import Callable
from typing import Any

from edrm.config import Scenario
from edrm.errors import ConfigError

#: The port ``edrm app`` serves on unless told otherwise (Panel's own default).
DEFAULT_PORT = 5006


def free_port(address: str = "127.0.0.1") -> int:
    """A port on ``address`` that nothing listens on now (the system picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind((address, 0))
        return int(probe.getsockname()[1])


def _check_port(port: Any) -> int:
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ConfigError(f"port: {port!r} is not allowed; an integer from 0 (any free port) to 65535 is required")
    return port


def serve_app(
    scenario: Scenario,
    *,
    port: int = DEFAULT_PORT,
    address: str = "127.0.0.1",
    show: bool = False,
    ready: Callable[[str], None] | None = None,
) -> None:
    """Serve the design page for ``scenario`` until Ctrl-C (each browser tab gets its own session).

    Parameters
    ----------
    scenario : Scenario
        Where each new page starts.
    port : int
        TCP port; 0 picks a free one.
    address : str
        The interface to listen on: the local machine only by default.
    show : bool
        Open the page in the default browser.
    ready : callable, optional
        ``ready(url)`` once the server listens (``edrm app`` prints the address).

    Raises
    ------
    ConfigError
        For a port out of range or one that is in use (named in the message).
    """
    if not isinstance(scenario, Scenario):
        raise ConfigError(f"scenario: a Scenario is required, got {type(scenario).__name__}")
    port = _check_port(port) or free_port(address)
    import panel as pn
    from panel.io.server import get_server

    from edrm.app._page import page

    pn.extension(notifications=False)
    loopback = address in ("127.0.0.1", "localhost", "::1")
    # the browser's Origin is checked against these; on another interface the page is reached by a name or
    # address the server cannot know, so any origin is let in (the docs say there is no login)
    origins: list[str] | str = [f"{name}:{port}" for name in ("127.0.0.1", "localhost")] if loopback else "*"
    try:
        server = get_server(
            {"/": lambda: page(scenario)}, port=port, address=address, show=False, start=False,
            title=f"edrm design page: {scenario.name}", websocket_origin=origins,
        )  # fmt: skip
    except OSError as error:
        raise ConfigError(f"port: {port} is not allowed; it cannot be served on {address} ({error.strerror})") from None
    url = f"http://{address}:{port}/"
    server.start()
    if ready is not None:
        ready(url)
    if show:
        server.io_loop.add_callback(server.show, "/")
    try:
        server.io_loop.start()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()


__all__ = ["DEFAULT_PORT", "free_port", "serve_app"]
