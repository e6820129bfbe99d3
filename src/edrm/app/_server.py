"""Serving the design page: ``edrm app`` on a local port, with every script and style served by the app itself.

Panel (on a Bokeh server) was chosen because its widgets, Bokeh plots and file download work from Python
alone, it serves its own JavaScript and CSS (no CDN), and a change reaches the browser as a patch over one
websocket, so the page redraws the plots without reloading.
"""

from __future__ import annotations

import errno
import socket
from collections.abc import Callable
from typing import Any

from edrm.config import Scenario
from edrm.errors import ConfigError

#: The port ``edrm app`` serves on unless told otherwise (Panel's own default).
DEFAULT_PORT = 5006


_ADDRESSES = (
    "a host name or IP address of this machine is required: 127.0.0.1 or localhost (this machine only, the "
    "default), 0.0.0.0 (every IPv4 interface) or the address of one of its interfaces"
)


def free_port(address: str = "127.0.0.1") -> int:
    """A port on ``address`` that nothing listens on now (the system picks it).

    Raises
    ------
    ConfigError
        If ``address`` does not resolve or is not an address of this machine (named in the message).
    """
    return listen_port(address, 0)


def listen_port(address: str, port: int, *, names: tuple[str, str] = ("address", "port")) -> int:
    """Check that the server can listen on ``address``, ``port`` now; the port (a free one for 0).

    Parameters
    ----------
    address : str
        A host name or IP address of this machine.
    port : int
        TCP port from 0 to 65535; 0 asks the system for a free one.
    names : (str, str)
        How the messages name the address and the port (``edrm app``: ``"--address"``, ``"--port"``).

    Raises
    ------
    ConfigError
        Naming the address if it is empty, does not resolve or is not one of this machine's; naming the port if
        it is out of range, in use or needs privileges the process lacks.
    """
    address_name, port_name = names
    port = _check_port(port, port_name)
    if not isinstance(address, str) or not address.strip():
        raise ConfigError(f"{address_name}: {address!r} is not allowed; {_ADDRESSES}")
    try:
        found = socket.getaddrinfo(address, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (OSError, UnicodeError) as error:  # socket.gaierror; UnicodeError: a label IDNA cannot encode
        reason = getattr(error, "strerror", None) or str(error)
        raise ConfigError(
            f"{address_name}: {address!r} is not allowed; it does not resolve ({reason}); {_ADDRESSES}"
        ) from None
    family, kind, protocol, _, where = found[0]
    with socket.socket(family, kind, protocol) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds: TIME_WAIT is free
        try:
            probe.bind(where)
        except OSError as error:
            raise _bind_error(error, address, port, names) from None
        return int(probe.getsockname()[1])


def _bind_error(error: OSError, address: str, port: int, names: tuple[str, str]) -> ConfigError:
    """What an ``OSError`` from binding ``address``, ``port`` means, naming the input at fault."""
    address_name, port_name = names
    reason = error.strerror or str(error)
    if isinstance(error, socket.gaierror):
        return ConfigError(f"{address_name}: {address!r} is not allowed; it does not resolve ({reason}); {_ADDRESSES}")
    if error.errno == errno.EADDRNOTAVAIL:
        return ConfigError(
            f"{address_name}: {address!r} is not allowed; it is not an address of this machine ({reason}); {_ADDRESSES}"
        )
    if error.errno == errno.EADDRINUSE:
        return ConfigError(
            f"{port_name}: {port} is not allowed; it cannot be served on {address} ({reason}): another program "
            "listens on it; choose another port, or 0 for a free one"
        )
    if error.errno == errno.EACCES:
        return ConfigError(
            f"{port_name}: {port} is not allowed; it cannot be served on {address} ({reason}): ports below 1024 "
            "need administrator rights; choose a port from 1024 to 65535, or 0 for a free one"
        )
    return ConfigError(f"{address_name} {address!r}, {port_name} {port}: the page cannot be served there ({reason})")


def _check_port(port: Any, name: str = "port") -> int:
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ConfigError(f"{name}: {port!r} is not allowed; an integer from 0 (any free port) to 65535 is required")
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
        For an address that does not resolve or is not this machine's, a port out of range, in use or
        privileged (see :func:`listen_port`).
    """
    if not isinstance(scenario, Scenario):
        raise ConfigError(f"scenario: a Scenario is required, got {type(scenario).__name__}")
    port = listen_port(address, port)  # before Panel's import: a bad address or port is refused at once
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
    except OSError as error:  # taken since listen_port looked
        raise _bind_error(error, address, port, ("address", "port")) from None
    url = f"http://[{address}]:{port}/" if ":" in address else f"http://{address}:{port}/"  # an IPv6 address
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


__all__ = ["DEFAULT_PORT", "free_port", "listen_port", "serve_app"]
