"""The dashboard's HTTP server (aiohttp), run in a thread of its own beside the ROS executor.

Pages: ``/`` (the live task) and ``/agent/<name>`` (one agent's console). API:
``GET /api/state`` (the planner's latest documents), ``GET /api/picture`` (the picture),
``POST /api/report`` (``{"kind": "node"|"hyperarc"|"failed", "name", "graph", "agent",
"reason"}``, answered with the planner's event), ``POST /api/undo``, ``POST /api/reset``.
``GET /ws`` is a WebSocket (aiohttp's own implementation) on which the server pushes
``{"type": "state", ...}`` whenever a planner document changes and ``{"type": "picture",
...}`` whenever the picture was redrawn.

Why aiohttp: one well-kept package (aio-libs) gives the HTTP server, the WebSocket protocol
and the client the tests use, with no other dependency to install; it runs on an asyncio
loop that lives in one thread, which keeps the web side apart from the rclpy executor.

Anything that changes state (the POSTs) needs the token when one is set (always when the
server is bound to an address that is not loopback), as ``Authorization: Bearer <token>``;
it must be sent as ``application/json`` and, from a browser, from this server's own pages
(the Origin is checked, on the WebSocket too), so another web site open in the same browser
can neither report nor listen. Every request must name the dashboard in its ``Host``
(DNS rebinding), every response forbids framing, and connections, send buffers, events and
the state are bounded (andor_planner/web/guard.py, sizes.py).
"""
from __future__ import annotations

import asyncio
from concurrent.futures import Future
import hmac
from importlib import resources
import ipaddress
import json
import secrets
import threading
import time
from typing import Any, Callable, Optional, Protocol

from aiohttp import web, WSCloseCode

from ..core.outcomes import RejectionCode
from ..core.problems import ReportFormatError
from ..core.reports import MAX_JSON_NESTING, MAX_REPORT_BYTES, nesting_exceeds, parse_report
from .guard import (BODY_TIMEOUT, HEADER_TIMEOUT, HostCheck, LimitedSite, max_connections,
                    QuietExceptions, same_origin, SECURITY_HEADERS)
from .picture import draw, Picture
from .sizes import bounded_state, summarise_event

REPORT_KINDS = ('node', 'hyperarc', 'failed')
#: The longest a POST waits for the planner's answer.
ANSWER_TIMEOUT = 10.0
#: A request body may be as long as a report may be (the planner refuses longer ones).
MAX_BODY_BYTES = MAX_REPORT_BYTES
_MAX_TEXT = 512
#: A WebSocket client that has not taken a message within this many seconds is dropped: a
#: page that does not read would otherwise have every push queued for it.
SEND_TIMEOUT = 5.0
_STATIC = {'dashboard.css': 'text/css', 'common.js': 'text/javascript',
           'dashboard.js': 'text/javascript', 'agent.js': 'text/javascript',
           'index.html': 'text/html', 'agent.html': 'text/html'}


class PlannerUnavailable(Exception):
    """No planner answers on the topic or service a request needs."""


class PlannerLink(Protocol):
    """What the server needs from the ROS side."""

    def snapshot(self) -> dict:
        """The planner's latest documents: planner, connected, events_connected,
        failures_supported, feasible, assignments, plan, events (oldest first), and what
        the picture is drawn from: graph (~/graph) and graph_state (~/graph_state), each a
        parsed JSON object or None. Each event is within sizes.MAX_EVENT_BYTES (summarised
        with sizes.summarise_event when it came larger)."""

    def report(self, kind: str, item: dict) -> 'Future[dict]':
        """Send one report; the future gets the planner's event. Raises PlannerUnavailable."""

    def trigger(self, service: str) -> 'Future[tuple[bool, dict]]':
        """Call ~/undo or ~/reset; the future gets (success, event). Raises
        PlannerUnavailable."""


def is_loopback(host: str) -> bool:
    """Whether a bind address only serves this machine."""
    if host in ('localhost', 'ip6-localhost'):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def server_token(host: str, token: str) -> str:
    """The token requests that change state must carry: the one given; where none is given,
    none on loopback and a new random one on any other address."""
    if token or is_loopback(host):
        return token
    return secrets.token_urlsafe(16)


class RequestError(Exception):
    """A request that cannot be served as sent: its HTTP status and the reason."""

    def __init__(self, status: int, reason: str):
        super().__init__(reason)
        self.status = status


def report_item(body: Any) -> tuple[str, dict]:
    """The report kind and the item to send, from a POST /api/report body; RequestError
    (400) with the reason when it is not a report."""
    if not isinstance(body, dict):
        raise RequestError(400, 'the body must be a JSON object')
    unknown = set(body) - {'kind', 'name', 'graph', 'agent', 'reason'}
    if unknown:
        raise RequestError(400, f'unknown key(s): {", ".join(sorted(unknown))}; expected '
                           'kind, name, graph, agent, reason')
    kind = body.get('kind')
    if kind not in REPORT_KINDS:
        raise RequestError(400, f'"kind" must be one of {", ".join(REPORT_KINDS)}, '
                           f'not {kind!r}')
    item = {}
    for key in ('name', 'graph', 'agent', 'reason'):
        value = body.get(key)
        if value is None and key != 'name':
            continue
        if not isinstance(value, str) or not value.strip():
            raise RequestError(400, f'"{key}" must be a non-empty string')
        if len(value) > _MAX_TEXT:
            raise RequestError(400, f'"{key}" is longer than {_MAX_TEXT} characters')
        item[key] = value
    if 'reason' in item and kind != 'failed':
        raise RequestError(400, '"reason" goes with kind "failed" only')
    try:
        # The planner's own reading of a report: what it would refuse as malformed is
        # refused here at once, with its code, and never sent.
        parse_report(json.dumps(item), failure=kind == 'failed')
    except ReportFormatError as err:
        raise MalformedReport(f'malformed report: {err}') from None
    return kind, item


class MalformedReport(RequestError):
    """A report the planner would refuse as malformed (400, code ``malformed``)."""

    code = RejectionCode.MALFORMED.value

    def __init__(self, reason: str):
        super().__init__(400, reason)


def _static_files() -> dict[str, tuple[bytes, str]]:
    folder = resources.files(__package__) / 'static'
    return {name: ((folder / name).read_bytes(), content_type)
            for name, content_type in _STATIC.items()}


class DashboardServer:
    """The web side of the dashboard: serves the pages and the API, pushes changes."""

    def __init__(self, link: PlannerLink, host: str = '127.0.0.1', port: int = 8080, *,
                 token: str = '', layout: str = 'auto', max_picture_items: int = 3000,
                 fold_inactive: str = 'auto', allowed_hosts: tuple[str, ...] = (),
                 log: Callable[[str], None] = print):
        """Raises ValueError on an `allowed_hosts` entry that is not a host name."""
        self.link = link
        self.host = host
        self.port = port
        self.token = token
        self.hosts = HostCheck(host, is_loopback(host), allowed_hosts)
        self.layout = layout
        self.max_picture_items = max_picture_items
        self.fold_inactive = fold_inactive
        self._log = log
        self._static = _static_files()
        self._peers: dict[web.WebSocketResponse, _Peer] = {}
        self.site: Optional[LimitedSite] = None
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._startup_error: Optional[BaseException] = None
        self._thread = threading.Thread(target=self._serve, name='dashboard-http',
                                        daemon=True)
        self._state_due = False
        self._picture: Optional[Picture] = None
        # The (graph, graph_state) documents the picture was drawn from (by identity: the
        # node keeps each document it received until a newer one comes).
        self._picture_source: Optional[tuple] = None
        self._drawing = False

    # ------------------------------------------------------------------------------------
    # life cycle (called from the ROS side's thread)
    def start(self, timeout: float = 30.0) -> None:
        """Bind and serve in the server's thread; raises OSError if the address cannot be
        bound (port in use, address not on this machine)."""
        self._thread.start()
        if not self._ready.wait(timeout):
            raise OSError(f'the web server did not start within {timeout} s')
        if self._startup_error is not None:
            raise self._startup_error

    @property
    def url(self) -> str:
        host = f'[{self.host}]' if ':' in self.host else self.host
        return f'http://{host}:{self.port}/'

    def stop(self) -> None:
        """Close every connection and stop the server's thread."""
        if self._thread.is_alive() and self._loop.is_running():
            self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=10)

    def changed(self) -> None:
        """Something in the snapshot changed: push it to every page (thread-safe; calls made
        before the loop takes them collapse into one push of the latest state)."""
        if self._loop.is_closed():
            return
        try:
            self._loop.call_soon_threadsafe(self._schedule_state)
        except RuntimeError:   # the loop closed meanwhile: shutting down
            pass

    # ------------------------------------------------------------------------------------
    # the server's thread
    def _serve(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._loop.set_exception_handler(QuietExceptions(self._log))
        app = web.Application(client_max_size=MAX_BODY_BYTES,
                              middlewares=[self._checked_host, self._errors_as_json])
        app.on_response_prepare.append(_security_headers)
        app.add_routes([
            web.get('/', self._page('index.html')),
            web.get('/agent/{name}', self._page('agent.html')),
            web.get('/static/{file}', self._static_file),
            web.get('/api/state', self._get_state),
            web.get('/api/picture', self._get_picture),
            web.get('/ws', self._websocket),
            web.post('/api/report', self._post_report),
            web.post('/api/undo', lambda request: self._post_trigger(request, 'undo')),
            web.post('/api/reset', lambda request: self._post_trigger(request, 'reset')),
        ])
        app.on_shutdown.append(self._close_sockets)
        # keepalive_timeout: aiohttp's keep-alive timer also runs from the moment a
        # connection opens, and closes it when no whole request came by then; it is the
        # header timeout (the default, an hour, let slow sockets pile up).
        runner = web.AppRunner(app, access_log=None, handle_signals=False,
                               keepalive_timeout=HEADER_TIMEOUT)
        try:
            self._loop.run_until_complete(runner.setup())
            site = self.site = LimitedSite(runner, self.host, self.port,
                                           limit=max_connections())
            self._loop.run_until_complete(site.start())
            self.port = runner.addresses[0][1]
        except BaseException as err:  # noqa: B902 - handed to start() in the ROS thread
            self._startup_error = err
            self._ready.set()
            self._loop.run_until_complete(runner.cleanup())
            self._loop.close()
            return
        self._ready.set()
        self._schedule_state()
        try:
            self._loop.run_forever()
        finally:
            self._loop.run_until_complete(runner.cleanup())
            # A redraw or a push still under way is dropped with the server.
            pending = asyncio.all_tasks(self._loop)
            for task in pending:
                task.cancel()
            self._loop.run_until_complete(asyncio.gather(*pending, return_exceptions=True))
            self._loop.close()

    async def _close_sockets(self, app: web.Application) -> None:
        for peer in list(self._peers.values()):
            peer.stop()
            await peer.ws.close(code=WSCloseCode.GOING_AWAY, message=b'dashboard stopping')

    def _schedule_state(self) -> None:
        if not self._state_due:
            self._state_due = True
            self._loop.call_soon(self._push_state)

    def _push_state(self) -> None:
        self._state_due = False
        snapshot = self.link.snapshot()
        self._send_all('state', self._state_message(snapshot))
        if self._new_picture_source(snapshot) is not None and not self._drawing:
            self._drawing = True
            self._loop.create_task(self._redraw())

    def _new_picture_source(self, snapshot: dict) -> Optional[tuple]:
        """The structure and state to draw, when both are there and not drawn yet."""
        source = (snapshot.get('graph'), snapshot.get('graph_state'))
        if source[0] is None or source[1] is None:
            return None
        if source[0].get('content_hash') != source[1].get('content_hash'):
            return None     # a graph switch under way: its other document is on its way
        drawn = self._picture_source
        if drawn is not None and drawn[0] is source[0] and drawn[1] is source[1]:
            return None
        return source

    async def _redraw(self) -> None:
        """Lay out the latest documents in a worker thread (Graphviz takes a while on big
        graphs); newer ones that came in meanwhile are drawn next, older ones never."""
        try:
            while (source := self._new_picture_source(self.link.snapshot())) is not None:
                picture = await self._loop.run_in_executor(
                    None, draw, *source, self.layout, self.max_picture_items,
                    self.fold_inactive)
                if self._picture is None or picture.layout != self._picture.layout:
                    self._log(f'picture: {picture.note}')
                self._picture, self._picture_source = picture, source
                self._send_all('picture', json.dumps({'type': 'picture',
                                                      'picture': picture.as_json()}))
        finally:
            self._drawing = False

    def _send_all(self, kind: str, message: str) -> None:
        for peer in list(self._peers.values()):
            peer.offer(kind, message)

    def _state_json(self, snapshot: dict) -> str:
        """The state document as JSON, within its size bound (sizes.bounded_state)."""
        state = {k: v for k, v in snapshot.items() if k not in ('graph', 'graph_state')}
        state['token_required'] = bool(self.token)
        state['layout'] = None if self._picture is None else self._picture.layout
        state['sent_at'] = time.time()
        return bounded_state(state)

    def _state_message(self, snapshot: dict) -> str:
        return '{"type": "state", "state": %s}' % self._state_json(snapshot)

    # ------------------------------------------------------------------------------------
    # handlers
    @web.middleware
    async def _checked_host(self, request: web.Request, handler):
        """Serve only requests that name this dashboard in their Host (DNS rebinding)."""
        if not self.hosts.allows(request.headers.get('Host'), self.port):
            return web.json_response({'error': f'this dashboard is not served as '
                                      f'{request.headers.get("Host", "(no Host)")!r}; to '
                                      'reach it by that name, add the name to its '
                                      'allowed_hosts parameter (-p allowed_hosts:="[\'NAME\']")'},
                                     status=421)
        return await handler(request)

    @web.middleware
    async def _errors_as_json(self, request: web.Request, handler):
        try:
            return await handler(request)
        except MalformedReport as err:
            return web.json_response({'error': str(err), 'code': err.code}, status=400)
        except RequestError as err:
            return web.json_response({'error': str(err)}, status=err.status)
        except PlannerUnavailable as err:
            return web.json_response({'error': str(err)}, status=503)
        except web.HTTPException as err:
            if err.status < 400 or not request.path.startswith('/api/'):
                raise
            # aiohttp's own refusals (body too large, wrong method) as JSON, like ours.
            return web.json_response({'error': err.text or err.reason}, status=err.status)
        except Exception as err:  # noqa: B902 - a bug: JSON, one log line, no traceback out
            if not request.path.startswith('/api/'):
                raise
            self._log(f'web server: {request.method} {request.path}: '
                      f'{type(err).__name__}: {err}')
            return web.json_response({'error': f'internal error in the dashboard '
                                      f'({type(err).__name__}); see its log'}, status=500)

    def _page(self, name: str):
        async def page(request: web.Request) -> web.Response:
            body, content_type = self._static[name]
            return web.Response(body=body, content_type=content_type, charset='utf-8',
                                headers={'Cache-Control': 'no-store'})
        return page

    async def _static_file(self, request: web.Request) -> web.Response:
        name = request.match_info['file']
        if name not in self._static or name.endswith('.html'):
            raise web.HTTPNotFound(text=f'no file {name}')
        body, content_type = self._static[name]
        return web.Response(body=body, content_type=content_type, charset='utf-8',
                            headers={'Cache-Control': 'no-store'})

    async def _get_state(self, request: web.Request) -> web.Response:
        return web.Response(text=self._state_json(self.link.snapshot()),
                            content_type='application/json')

    async def _get_picture(self, request: web.Request) -> web.Response:
        if self._picture is None:
            raise RequestError(503, 'no picture yet: the planner has not published its '
                               'graph and graph_state')
        return web.json_response(self._picture.as_json())

    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        if not same_origin(request):
            # A WebSocket is not bound by the same-origin policy: without this, any web
            # site open in a browser on the cell's network could read the state and events.
            raise RequestError(403, f'connections from {request.headers["Origin"]} are not '
                               'accepted; use the dashboard\'s own pages')
        ws = web.WebSocketResponse(heartbeat=20.0)
        await ws.prepare(request)
        peer = self._peers[ws] = _Peer(ws, request.transport, self._dropped)
        try:
            peer.offer('state', self._state_message(self.link.snapshot()))
            if self._picture is not None:
                peer.offer('picture', json.dumps({'type': 'picture',
                                                  'picture': self._picture.as_json()}))
            async for _ in ws:
                pass    # the pages only listen
        finally:
            peer.stop()
            self._peers.pop(ws, None)
        return ws

    def _dropped(self, peer: '_Peer') -> None:
        self._peers.pop(peer.ws, None)
        self._log(f'web server: a WebSocket client took no message for {SEND_TIMEOUT:g} s; '
                  'dropped it')

    async def _checked_body(self, request: web.Request) -> Any:
        """The JSON body of a state-changing request, after the token and origin checks."""
        if self.token:
            given = request.headers.get('Authorization', '')
            if not hmac.compare_digest(given.encode(), f'Bearer {self.token}'.encode()):
                raise RequestError(401, 'this dashboard needs its token: send '
                                   '"Authorization: Bearer <token>" (open the page with '
                                   '?token=<token>)')
        if not same_origin(request):
            raise RequestError(403, f'requests from {request.headers["Origin"]} are not '
                               'accepted; use the dashboard\'s own pages')
        if not request.can_read_body:
            return None
        if request.content_type != 'application/json':
            raise RequestError(415, 'send the body as application/json')
        try:
            text = await asyncio.wait_for(request.text(), BODY_TIMEOUT)
        except asyncio.TimeoutError:
            raise RequestError(408, f'the body did not arrive within {BODY_TIMEOUT:g} s') \
                from None
        if nesting_exceeds(text):
            raise RequestError(400, f'the body is not a report: JSON nested more than '
                               f'{MAX_JSON_NESTING} levels deep')
        try:
            return json.loads(text)
        except RecursionError:
            raise RequestError(400, 'the body is not a report: JSON nested too deeply') \
                from None
        except ValueError as err:
            raise RequestError(400, f'the body is not JSON: {err}') from None

    async def _post_report(self, request: web.Request) -> web.Response:
        kind, item = report_item(await self._checked_body(request))
        event = summarise_event(await self._answer(self.link.report(kind, item),
                                                   f'the {kind} report'))
        if event.get('accepted'):
            return web.json_response({'event': event})
        if event.get('code') == MalformedReport.code:
            # Refused unread (a rule the local check does not know yet): the request's fault.
            return web.json_response({'error': event.get('reason', 'malformed report'),
                                      'code': MalformedReport.code, 'event': event},
                                     status=400)
        return web.json_response({'event': event}, status=409)

    async def _post_trigger(self, request: web.Request, service: str) -> web.Response:
        await self._checked_body(request)
        success, event = await self._answer(self.link.trigger(service), service)
        return web.json_response({'success': success, 'event': summarise_event(event)},
                                 status=200 if success else 409)

    async def _answer(self, future: Future, what: str):
        try:
            return await asyncio.wait_for(asyncio.wrap_future(future), ANSWER_TIMEOUT)
        except asyncio.TimeoutError:
            future.cancel()
            raise RequestError(504, f'the planner did not answer {what} within '
                               f'{ANSWER_TIMEOUT:g} s') from None


async def _security_headers(request: web.Request, response: web.StreamResponse) -> None:
    """Every response, errors and the WebSocket's handshake included."""
    for name, value in SECURITY_HEADERS.items():
        response.headers.setdefault(name, value)


class _Peer:
    """One WebSocket client and what is still to be sent to it.

    At most one message of each type waits (a newer state replaces the waiting one: the
    page wants the latest), so a client that reads slowly costs at most one state, one
    picture and aiohttp's write buffer; one that takes no message within `SEND_TIMEOUT` is
    dropped (its connection aborted), so a client that never reads costs nothing for long.
    """

    def __init__(self, ws: web.WebSocketResponse, transport: Optional[asyncio.Transport],
                 dropped: Callable[['_Peer'], None]):
        self.ws = ws
        self._transport = transport
        self._dropped = dropped
        self._waiting: dict[str, str] = {}
        self._task: Optional[asyncio.Task] = None

    def offer(self, kind: str, message: str) -> None:
        """Send `message` when the client has taken what went before (replacing a waiting
        message of the same kind)."""
        if self.ws.closed:
            return
        self._waiting.pop(kind, None)     # the newer one goes last, after the other kind
        self._waiting[kind] = message
        if self._task is None or self._task.done():
            self._task = asyncio.get_running_loop().create_task(self._send())

    def stop(self) -> None:
        """Send nothing more."""
        self._waiting.clear()
        if self._task is not None and self._task is not asyncio.current_task():
            self._task.cancel()

    async def _send(self) -> None:
        while self._waiting and not self.ws.closed:
            kind = next(iter(self._waiting))
            message = self._waiting.pop(kind)
            try:
                await asyncio.wait_for(self.ws.send_str(message), SEND_TIMEOUT)
            except asyncio.TimeoutError:
                self._waiting.clear()
                if self._transport is not None:
                    self._transport.abort()
                self._dropped(self)
                return
            except (ConnectionError, RuntimeError):
                self._waiting.clear()
                return
