"""Who may talk to the dashboard, and how much: the checks that keep it safe on a network.

* `HostCheck`: the ``Host`` header must be one of the dashboard's own names (DNS rebinding:
  a page of another site, its name re-pointed at this machine, would otherwise be served as
  if it were the dashboard's own, Origin and all).
* `same_origin`: a browser's ``Origin`` must be the dashboard's own (POSTs and the
  WebSocket), so another web site open in the same browser can neither report nor listen.
* `SECURITY_HEADERS`: no framing (a framed Done button could be clicked by deceit), no MIME
  sniffing, no referrer, and a Content-Security-Policy that loads only the package's files.
* `LimitedSite`: at most `max_connections` connections; the oldest idle one (a request
  header that never ends, a keep-alive connection nobody uses) makes room for a new one.
  Together with aiohttp's keep-alive timer, which closes a connection that has not sent a
  whole request within `HEADER_TIMEOUT`, slow sockets cannot starve the pages or run the
  process out of file descriptors.
* `QuietExceptions`: the asyncio loop's error reports, each kind at most once a minute and
  resource exhaustion (EMFILE) without a traceback, so a flood cannot fill the log.
"""
from __future__ import annotations

import asyncio
import errno
import ipaddress
import resource
import socket
import time
import traceback
from typing import Callable, Iterable, Optional
from urllib.parse import urlsplit

from aiohttp import web

#: A connection must have sent a whole request header this long after it opened (or after
#: its previous request): aiohttp's keep-alive timer closes it otherwise.
HEADER_TIMEOUT = 10.0
#: A request body must have arrived this long after its header.
BODY_TIMEOUT = 10.0
#: Connections served at once at most (fewer when the process may open few files).
MAX_CONNECTIONS = 256
#: The same kind of loop error is logged at most once in this many seconds.
LOG_INTERVAL = 60.0

LOOPBACK_NAMES = frozenset({'localhost', '127.0.0.1', '::1', 'ip6-localhost'})

#: Every response: the pages load their own files only and are never framed.
CONTENT_SECURITY_POLICY = ("default-src 'none'; script-src 'self'; style-src 'self'; "
                           "img-src 'self' data:; connect-src 'self'; base-uri 'none'; "
                           "form-action 'none'; frame-ancestors 'none'")
SECURITY_HEADERS = {'Content-Security-Policy': CONTENT_SECURITY_POLICY,
                    'X-Frame-Options': 'DENY', 'X-Content-Type-Options': 'nosniff',
                    'Referrer-Policy': 'no-referrer'}


def max_connections() -> int:
    """`MAX_CONNECTIONS`, or a quarter of the open-file limit where that is lower (the rest
    is for ROS, DDS and the picture's subprocesses)."""
    soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft == resource.RLIM_INFINITY:
        return MAX_CONNECTIONS
    return max(8, min(MAX_CONNECTIONS, soft // 4))


def split_host(value: str) -> tuple[str, Optional[int]]:
    """A Host header (or an `allowed_hosts` entry) as (name, port): the name lower case,
    without a trailing dot or an IPv6 literal's brackets; port None when not given. A value
    that is no host at all gives ('', None)."""
    try:
        parts = urlsplit(f'//{value.strip()}')
        name, port = parts.hostname or '', parts.port
    except ValueError:      # a port that is not a number, a broken IPv6 literal
        return '', None
    if parts.username is not None or parts.path or parts.query or parts.fragment:
        return '', None
    return name.rstrip('.'), port


def _is_address(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
        return True
    except ValueError:
        return False


def _local_address(name: str) -> bool:
    """Whether an IP address is one of this machine's (it can be bound)."""
    family = socket.AF_INET6 if ':' in name else socket.AF_INET
    try:
        with socket.socket(family, socket.SOCK_DGRAM) as probe:
            probe.bind((name, 0))
        return True
    except OSError:
        return False


class HostCheck:
    """Which ``Host`` headers the dashboard answers.

    Bound to loopback: the loopback names (and the bound address). Bound to another
    address: also that address, or for a wildcard (0.0.0.0, ::) any address of this
    machine, and the machine's host names. Always: the names of `allowed` (the
    `allowed_hosts` parameter), each ``name`` (with the dashboard's port, or none) or
    ``name:port``. A rebinding attack always comes with the attacker's own name, which is
    none of these.
    """

    def __init__(self, bound: str, loopback: bool, allowed: Iterable[str] = ()):
        self.bound = bound.lower()
        self.loopback = loopback
        self.names = set(LOOPBACK_NAMES) | {split_host(self.bound)[0] or self.bound}
        self.wildcard = self.bound in ('0.0.0.0', '::', '')
        if not loopback:
            for name in (socket.gethostname(), socket.getfqdn()):
                self.names.add(name.lower().rstrip('.'))
        self.with_port: set[tuple[str, int]] = set()
        for entry in allowed:
            name, port = split_host(entry)
            if not name:
                raise ValueError(f'allowed_hosts: {entry!r} is not a host name (name or '
                                 'name:port)')
            if port is None:
                self.names.add(name)
            else:
                self.with_port.add((name, port))
        self._local: dict[str, bool] = {}

    def allows(self, header: Optional[str], port: int) -> bool:
        """Whether a request with this Host header is for this dashboard (on `port`)."""
        if not header:
            return False
        name, given = split_host(header)
        if not name:
            return False
        if (name, given) in self.with_port:
            return True
        if given not in (None, port) or (given is None and port != 80):
            # Browsers leave the port out only for 80, so another port named nothing we
            # serve on.
            return False
        if name in self.names:
            return True
        if self.wildcard and _is_address(name):
            if name not in self._local:
                self._local[name] = _local_address(name)
            return self._local[name]
        return False


def same_origin(request: web.Request) -> bool:
    """Whether a request sent no Origin (not a browser's cross-site request) or its
    Origin is this server's own (scheme, host and port as the request's Host says)."""
    origin = request.headers.get('Origin')
    if origin is None:
        return True
    try:
        parts = urlsplit(origin)
    except ValueError:
        return False
    return parts.scheme in ('http', 'https') and parts.netloc.lower() == request.host.lower()


class LimitedSite(web.TCPSite):
    """aiohttp's TCP site with a bound on the connections served at once.

    Past `limit`, a new connection first closes the oldest one that waits for a request
    (aiohttp's handler is then idle: a header still trickling in, an unused keep-alive
    connection); when every connection is busy (requests in progress, WebSockets) the new
    one is answered 503 and closed. The file descriptors the web side holds stay bounded.
    """

    def __init__(self, runner: web.BaseRunner, host: str, port: int, *, limit: int,
                 **kwargs):
        super().__init__(runner, host, port, **kwargs)
        self.limit = limit
        self.refused = 0
        self.evicted = 0
        #: The connections counted against the limit, oldest first.
        self._open: dict['_Counted', None] = {}

    async def start(self) -> None:
        """Listen, handing each new connection to aiohttp only once there is room."""
        await web.BaseSite.start(self)
        server = self._runner.server
        assert server is not None
        self._server = await asyncio.get_running_loop().create_server(
            lambda: self._admit(server), self._host, self._port, backlog=self._backlog,
            reuse_address=self._reuse_address, reuse_port=self._reuse_port)
        self._bound_port = self._server.sockets[0].getsockname()[1]

    def _admit(self, server: web.Server) -> asyncio.BaseProtocol:
        # Counted here, when asyncio accepts, not when aiohttp's handler starts: one turn
        # of the loop accepts up to a backlog of connections before any of them starts.
        if len(self._open) >= self.limit:
            idle = next((c for c in self._open if c.idle()), None)
            if idle is None:
                self.refused += 1
                return _Refusal()
            self.evicted += 1
            self.release(idle)
            idle.handler.force_close()
        connection = _Counted(server(), self)
        self._open[connection] = None
        return connection

    def release(self, connection: '_Counted') -> None:
        """A connection no longer counted (closed, or being closed)."""
        self._open.pop(connection, None)


class _Counted(asyncio.Protocol):
    """aiohttp's handler of one connection, seen by the site that counts it (the transport
    talks to this, this to the handler)."""

    def __init__(self, handler: asyncio.Protocol, site: LimitedSite):
        self.handler = handler
        self._site = site

    def idle(self) -> bool:
        """Whether the handler waits for a request. `_waiter` is the future aiohttp's
        handler awaits the next request on: in aiohttp 3.x the one sign that a
        connection is between requests (none before it started, during a request or on a
        WebSocket)."""
        return getattr(self.handler, '_waiter', None) is not None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.handler.connection_made(transport)

    def data_received(self, data: bytes) -> None:
        self.handler.data_received(data)

    def eof_received(self) -> Optional[bool]:
        return self.handler.eof_received()

    def pause_writing(self) -> None:
        self.handler.pause_writing()

    def resume_writing(self) -> None:
        self.handler.resume_writing()

    def connection_lost(self, exc: Optional[Exception]) -> None:
        self._site.release(self)
        self.handler.connection_lost(exc)


class _Refusal(asyncio.Protocol):
    """A connection beyond the limit: told so, and closed."""

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        body = b'{"error": "the dashboard is serving too many connections; try again"}'
        transport.write(b'HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json'
                        b'\r\nConnection: close\r\nContent-Length: %d\r\n\r\n' % len(body)
                        + body)
        transport.close()


class QuietExceptions:
    """An asyncio exception handler that logs each kind of error at most once every
    `interval` s (with how many were left out), and running out of file descriptors or
    memory as one line without a traceback: asyncio's accept loop reports EMFILE once a
    second, each with a traceback, for as long as it lasts."""

    _EXHAUSTED = (errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM)

    def __init__(self, log: Callable[[str], None], interval: float = LOG_INTERVAL,
                 clock: Callable[[], float] = time.monotonic):
        self._log = log
        self._interval = interval
        self._clock = clock
        self._last: dict[str, float] = {}
        self._skipped: dict[str, int] = {}
        self._traced: set[str] = set()

    def __call__(self, loop: asyncio.AbstractEventLoop, context: dict) -> None:
        """The handler (`loop.set_exception_handler(handler)`)."""
        error = context.get('exception')
        message = context.get('message', 'error in the event loop')
        exhausted = isinstance(error, OSError) and error.errno in self._EXHAUSTED
        key = f'{message}/{type(error).__name__}/{getattr(error, "errno", "")}'
        now = self._clock()
        if key in self._last and now - self._last[key] < self._interval:
            self._skipped[key] = self._skipped.get(key, 0) + 1
            return
        self._last[key] = now
        skipped = self._skipped.pop(key, 0)
        more = f' ({skipped} more like it in the last {self._interval:g} s)' if skipped else ''
        if exhausted:
            self._log(f'web server: {message}: {error.strerror}{more}; new connections wait '
                      '(raise the open-file limit, ulimit -n, or find who holds them)')
        elif error is None:
            self._log(f'web server: {message}{more}')
        else:
            # The first of its kind with its traceback (a bug to find), later ones without.
            trace = '' if key in self._traced else '\n' + ''.join(
                traceback.format_exception(error)).rstrip()
            self._traced.add(key)
            self._log(f'web server: {message}: {type(error).__name__}: {error}{more}{trace}')
