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
(the Origin is checked), so another web site open in the same browser cannot report.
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
from urllib.parse import urlsplit

from aiohttp import web, WSCloseCode

from ..core.reports import MAX_REPORT_BYTES
from .picture import draw, Picture

REPORT_KINDS = ('node', 'hyperarc', 'failed')
#: The longest a POST waits for the planner's answer.
ANSWER_TIMEOUT = 10.0
#: A request body may be as long as a report may be (the planner refuses longer ones).
MAX_BODY_BYTES = MAX_REPORT_BYTES
_MAX_TEXT = 512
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
        parsed JSON object or None."""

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
    return kind, item


def _static_files() -> dict[str, tuple[bytes, str]]:
    folder = resources.files(__package__) / 'static'
    return {name: ((folder / name).read_bytes(), content_type)
            for name, content_type in _STATIC.items()}


class DashboardServer:
    """The web side of the dashboard: serves the pages and the API, pushes changes."""

    def __init__(self, link: PlannerLink, host: str = '127.0.0.1', port: int = 8080, *,
                 token: str = '', layout: str = 'auto', max_picture_items: int = 3000,
                 fold_inactive: str = 'auto', log: Callable[[str], None] = print):
        self.link = link
        self.host = host
        self.port = port
        self.token = token
        self.layout = layout
        self.max_picture_items = max_picture_items
        self.fold_inactive = fold_inactive
        self._log = log
        self._static = _static_files()
        self._sockets: set[web.WebSocketResponse] = set()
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
        app = web.Application(client_max_size=MAX_BODY_BYTES,
                              middlewares=[self._errors_as_json])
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
        runner = web.AppRunner(app, access_log=None, handle_signals=False)
        try:
            self._loop.run_until_complete(runner.setup())
            site = web.TCPSite(runner, self.host, self.port)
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
        for ws in list(self._sockets):
            await ws.close(code=WSCloseCode.GOING_AWAY, message=b'dashboard stopping')

    def _schedule_state(self) -> None:
        if not self._state_due:
            self._state_due = True
            self._loop.call_soon(self._push_state)

    def _push_state(self) -> None:
        self._state_due = False
        snapshot = self.link.snapshot()
        message = json.dumps({'type': 'state', 'state': self._state_json(snapshot)})
        self._send_all(message)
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
                self._send_all(json.dumps({'type': 'picture', 'picture': picture.as_json()}))
        finally:
            self._drawing = False

    def _send_all(self, message: str) -> None:
        for ws in list(self._sockets):
            if ws.closed:
                self._sockets.discard(ws)
            else:
                self._loop.create_task(self._send(ws, message))

    async def _send(self, ws: web.WebSocketResponse, message: str) -> None:
        try:
            await ws.send_str(message)
        except (ConnectionError, RuntimeError):
            self._sockets.discard(ws)

    def _state_json(self, snapshot: dict) -> dict:
        state = {k: v for k, v in snapshot.items() if k not in ('graph', 'graph_state')}
        state['token_required'] = bool(self.token)
        state['layout'] = None if self._picture is None else self._picture.layout
        state['sent_at'] = time.time()
        return state

    # ------------------------------------------------------------------------------------
    # handlers
    @web.middleware
    async def _errors_as_json(self, request: web.Request, handler):
        try:
            return await handler(request)
        except RequestError as err:
            return web.json_response({'error': str(err)}, status=err.status)
        except PlannerUnavailable as err:
            return web.json_response({'error': str(err)}, status=503)
        except web.HTTPException as err:
            if err.status < 400 or not request.path.startswith('/api/'):
                raise
            # aiohttp's own refusals (body too large, wrong method) as JSON, like ours.
            return web.json_response({'error': err.text or err.reason}, status=err.status)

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
        state = self._state_json(self.link.snapshot())
        return web.json_response(state, dumps=lambda doc: json.dumps(doc, ensure_ascii=False))

    async def _get_picture(self, request: web.Request) -> web.Response:
        if self._picture is None:
            raise RequestError(503, 'no picture yet: the planner has not published its '
                               'graph and graph_state')
        return web.json_response(self._picture.as_json())

    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=20.0)
        await ws.prepare(request)
        self._sockets.add(ws)
        try:
            await ws.send_str(json.dumps({'type': 'state',
                                          'state': self._state_json(self.link.snapshot())}))
            if self._picture is not None:
                await ws.send_str(json.dumps({'type': 'picture',
                                              'picture': self._picture.as_json()}))
            async for _ in ws:
                pass    # the pages only listen
        finally:
            self._sockets.discard(ws)
        return ws

    async def _checked_body(self, request: web.Request) -> Any:
        """The JSON body of a state-changing request, after the token and origin checks."""
        if self.token:
            given = request.headers.get('Authorization', '')
            if not hmac.compare_digest(given.encode(), f'Bearer {self.token}'.encode()):
                raise RequestError(401, 'this dashboard needs its token: send '
                                   '"Authorization: Bearer <token>" (open the page with '
                                   '?token=<token>)')
        origin = request.headers.get('Origin')
        if origin is not None and urlsplit(origin).netloc != request.host:
            raise RequestError(403, f'requests from {origin} are not accepted; use the '
                               'dashboard\'s own pages')
        if not request.can_read_body:
            return None
        if request.content_type != 'application/json':
            raise RequestError(415, 'send the body as application/json')
        try:
            return await request.json()
        except ValueError as err:
            raise RequestError(400, f'the body is not JSON: {err}') from None

    async def _post_report(self, request: web.Request) -> web.Response:
        kind, item = report_item(await self._checked_body(request))
        event = await self._answer(self.link.report(kind, item), f'the {kind} report')
        return web.json_response({'event': event}, status=200 if event.get('accepted')
                                 else 409)

    async def _post_trigger(self, request: web.Request, service: str) -> web.Response:
        await self._checked_body(request)
        success, event = await self._answer(self.link.trigger(service), service)
        return web.json_response({'success': success, 'event': event},
                                 status=200 if success else 409)

    async def _answer(self, future: Future, what: str):
        try:
            return await asyncio.wait_for(asyncio.wrap_future(future), ANSWER_TIMEOUT)
        except asyncio.TimeoutError:
            future.cancel()
            raise RequestError(504, f'the planner did not answer {what} within '
                               f'{ANSWER_TIMEOUT:g} s') from None
