"""The local web server of ``jaxflight fly`` and ``jaxflight view`` (aiohttp, bound to 127.0.0.1 only).

Routes:
  ``GET /``            the page (``static/index.html``), ``GET /static/...`` its files (three.js vendored);
  ``GET /api/config``  {"mode": "fly" | "view", "geometry": the aircraft drawing, "fly": simulator config};
  ``GET /api/replay``  (view) the recording as JSON (``replay.replay_data``);
  ``GET /ws``          (fly) WebSocket: the server sends ``{"type": "config"}`` once and ``{"type":
                       "state", ...}`` (``FlightSimulator.snapshot``) about 60 times a second; the page
                       sends the messages of ``flight.parse_message``; each is answered with
                       ``{"type": "ack", "for": type}`` or, when it is not accepted, ``{"type": "error",
                       "message": ...}`` and changes nothing.

The flight loop runs in the server's event loop: every tick it advances the simulator by the
elapsed wall time, sends the state to every page, and feeds the optional Tacview recorder and
FlightGear sender. An exception in a handler or a tick is logged and the server carries on.
"""

from __future__ import annotations

import asyncio
import errno
import json
import logging
import socket
import sys
from pathlib import Path
from types import SimpleNamespace

from aiohttp import WSMsgType, web

from .flight import MAX_MESSAGE, MessageError, parse_message

STATIC = Path(__file__).parent / "static"
HOST = "127.0.0.1"
TICK_S = 1.0 / 60.0
#: ACMI frames of a live flight, at most one per this much simulated time [s].
ACMI_INTERVAL_S = 0.05
log = logging.getLogger("jaxflight.viewer")

SIM = web.AppKey("simulator", object)
CLIENTS = web.AppKey("clients", set)
CONFIG = web.AppKey("config", dict)
REPLAY = web.AppKey("replay", object)
EXPORTS = web.AppKey("exports", dict)
TASK = web.AppKey("task", object)


class PortInUseError(ValueError):
    """The chosen port is taken on 127.0.0.1."""


def _port_message(port: int) -> str:
    return (f"--port {port}: {HOST}:{port} is already in use (another jaxflight fly / view, or another program); "
            "choose another with --port, or --port 0 for any free one")


def check_port(port: int) -> None:
    """Raise ``PortInUseError`` (or ``ValueError`` for a bad number) unless the port can be bound on 127.0.0.1."""
    if not 0 <= int(port) < 65536:
        raise ValueError(f"--port must be in 0..65535, got {port}")
    if port == 0:
        return
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        s.bind((HOST, int(port)))
    except OSError as err:
        if err.errno == errno.EADDRINUSE:
            raise PortInUseError(_port_message(port)) from None
        raise ValueError(f"--port {port}: cannot listen on {HOST}:{port} ({err.strerror})") from None
    finally:
        s.close()


# ---------------------------------------------------------------------------------------------- handlers

async def index(request: web.Request) -> web.StreamResponse:
    return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})


async def api_config(request: web.Request) -> web.Response:
    return web.json_response(request.app[CONFIG])


async def api_replay(request: web.Request) -> web.Response:
    replay = request.app[REPLAY]
    if replay is None:
        return web.json_response({"error": "this server flies live (jaxflight fly); there is no replay"}, status=404)
    return web.Response(text=replay, content_type="application/json")


async def websocket(request: web.Request) -> web.StreamResponse:
    app = request.app
    sim = app[SIM]
    if sim is None:
        return web.json_response({"error": "this server replays (jaxflight view); there is no live flight"},
                                 status=404)
    ws = web.WebSocketResponse(max_msg_size=16 * MAX_MESSAGE, heartbeat=30.0)
    await ws.prepare(request)
    app[CLIENTS].add(ws)
    try:
        await ws.send_json({"type": "config", **app[CONFIG]["fly"]})
        async for msg in ws:
            if msg.type == WSMsgType.TEXT:
                try:
                    kind, fields = parse_message(msg.data)
                    sim.apply(kind, fields)
                except MessageError as err:
                    await ws.send_json({"type": "error", "message": str(err)})
                    continue
                await ws.send_json({"type": "ack", "for": kind})
            elif msg.type == WSMsgType.BINARY:
                await ws.send_json({"type": "error", "message": "binary messages are not accepted: send JSON text"})
            elif msg.type == WSMsgType.ERROR:
                log.warning("websocket closed with %s", ws.exception())
                break
    finally:
        app[CLIENTS].discard(ws)
    return ws


# ---------------------------------------------------------------------------------------------- flight loop

def _export_tick(sim, exports: dict, snap: dict) -> None:
    """Feed one state to the Tacview recorder and the FlightGear sender (if any)."""
    acmi = exports.get("acmi")
    if acmi is not None and sim.flight_time - exports.get("acmi_t", -1.0) >= ACMI_INTERVAL_S - 1e-9:
        exports["acmi_t"] = sim.flight_time
        hud = snap["hud"]
        acmi.frame(sim.flight_time, {"1": (snap["position"], snap["quaternion"],
                                           {"TAS": f"{hud['airspeed']:.2f}", "AOA": f"{hud['alpha_deg']:.2f}"})})
        if sim.flight_time - exports.get("acmi_flushed", 0.0) >= 1.0:  # readable while the flight goes on
            exports["acmi_flushed"] = sim.flight_time
            acmi.flush()
    fg = exports.get("fgfs")
    if fg is not None:
        import numpy as np

        from ..export.kinematics import air_angles

        alpha, beta, _ = air_angles(np.asarray(snap["quaternion"]), np.asarray(snap["velocity"]))
        fg.send_state(snap["position"], snap["velocity"], snap["quaternion"], snap["angular_velocity"],
                      specific_force=snap["specific_force"], density_ratio=snap["hud"]["density_ratio"],
                      alpha=float(alpha), beta=float(beta), stall=float(snap["hud"]["stall"]),
                      controls=SimpleNamespace(**snap["controls"]))


async def _flight_loop(app: web.Application) -> None:
    sim, clients, exports = app[SIM], app[CLIENTS], app[EXPORTS]
    loop = asyncio.get_running_loop()
    last = loop.time()
    while True:
        await asyncio.sleep(TICK_S)
        try:
            now = loop.time()
            elapsed, last = now - last, now
            if not clients:  # the flight runs while a page watches it
                continue
            sim.advance(elapsed)
            snap = sim.snapshot()
            _export_tick(sim, exports, snap)
            text = json.dumps(snap)
            for ws in list(clients):
                if not ws.closed:
                    try:
                        await ws.send_str(text)
                    except (ConnectionError, RuntimeError):
                        clients.discard(ws)
        except asyncio.CancelledError:
            raise
        except Exception:  # noqa: BLE001 - one bad tick must not stop the server
            log.exception("flight loop tick failed")


async def _start_loop(app: web.Application) -> None:
    if app[SIM] is not None:
        app[TASK] = asyncio.create_task(_flight_loop(app))


async def _stop_loop(app: web.Application) -> None:
    task = app.get(TASK)
    if task is not None:
        task.cancel()
        try:
            await task
        except asyncio.CancelledError:
            pass
    for ws in list(app[CLIENTS]):
        await ws.close()
    for item in app[EXPORTS].values():
        close = getattr(item, "close", None)
        if close is not None:
            close()


@web.middleware
async def _errors(request: web.Request, handler):
    """Unexpected exceptions become a 500 with a message; the server keeps serving."""
    try:
        return await handler(request)
    except web.HTTPException:
        raise
    except Exception as err:  # noqa: BLE001 - one bad request must not stop the server
        log.exception("request %s failed", request.path)
        return web.json_response({"error": f"{type(err).__name__}: {err}"}, status=500)


def create_app(*, geometry: dict, simulator=None, replay: dict | None = None, acmi=None, fgfs=None,
               title: str = "") -> web.Application:
    """The aiohttp application: ``simulator`` (a ``FlightSimulator``) for fly, ``replay`` (from
    ``replay.replay_data``) for view; ``acmi`` (an ``AcmiWriter``) and ``fgfs`` (a ``FlightGearSender``)
    are fed by the flight loop."""
    if (simulator is None) == (replay is None):
        raise ValueError("create_app: give a simulator (fly) or a replay (view), not both")
    app = web.Application(middlewares=[_errors], client_max_size=1024 * 64)
    app[SIM] = simulator
    app[CLIENTS] = set()
    app[REPLAY] = None if replay is None else json.dumps(replay, separators=(",", ":"))
    exports = {}
    if acmi is not None:
        acmi.add_object("1", name=geometry["name"], color="Blue")
        exports["acmi"] = acmi
    if fgfs is not None:
        exports["fgfs"] = fgfs
    app[EXPORTS] = exports
    app[CONFIG] = {"mode": "fly" if simulator is not None else "view", "title": title, "geometry": geometry,
                   "fly": simulator.config() if simulator is not None else None}
    app.router.add_get("/", index)
    app.router.add_get("/api/config", api_config)
    app.router.add_get("/api/replay", api_replay)
    app.router.add_get("/ws", websocket)
    app.router.add_static("/static/", STATIC, follow_symlinks=False)
    app.on_startup.append(_start_loop)
    app.on_cleanup.append(_stop_loop)
    return app


def serve(app: web.Application, port: int, *, label: str = "jaxflight", stop: asyncio.Event | None = None) -> int:
    """Serve on 127.0.0.1:port until interrupted (Ctrl-C); prints the URL to open. Returns 0.

    Raises ``PortInUseError`` if the port is taken.
    """

    async def main():
        runner = web.AppRunner(app, handle_signals=False, access_log=None)
        await runner.setup()
        site = web.TCPSite(runner, HOST, port, reuse_address=False)
        try:
            await site.start()
        except OSError as err:
            await runner.cleanup()
            if err.errno == errno.EADDRINUSE:
                raise PortInUseError(_port_message(port)) from None
            raise ValueError(f"--port {port}: cannot listen on {HOST}:{port} ({err.strerror})") from None
        actual = runner.addresses[0][1]
        print(f"{label}: open http://{HOST}:{actual}/ in a browser (Ctrl-C stops)", flush=True)
        try:
            await (stop.wait() if stop is not None else asyncio.Event().wait())
        finally:
            await runner.cleanup()

    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        print(f"{label}: stopped", file=sys.stderr)
    return 0
