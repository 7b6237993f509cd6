"""The studio's HTTP server: a session (token, private folder, documents), the security checks
every request passes, the route table the API modules fill, and the static page.

A handler is ``handler(studio, request) -> Response`` registered with ``@route(METHOD, PATH)``;
it raises ``StudioError(status, message)`` (or any ``NormaltoolsError``, answered 400) for a
request it refuses. Every answer to a refused request is one line of JSON, ``{"error": "..."}``.
"""

from __future__ import annotations

import dataclasses
import hmac
import http.cookies
import json
import logging
import re
import secrets
import shutil
import tempfile
import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

import numpy as np

from ..errors import NormaltoolsError, UsageError

__all__ = [
    "DEFAULT_MAX_UPLOAD",
    "HOST",
    "SECURITY_HEADERS",
    "STATIC_TYPES",
    "Document",
    "Request",
    "Response",
    "ROUTES",
    "Studio",
    "StudioError",
    "guess_kind",
    "open_file",
    "route",
    "static_files",
]

log = logging.getLogger(__name__)

#: Largest request body accepted, in bytes (``--max-upload``): a 1M-triangle glTF is ≈ 50 MB.
DEFAULT_MAX_UPLOAD = 256 * 2**20

#: The only interface the server listens on.
HOST = "127.0.0.1"

#: Headers on every answer: no caching, no sniffing, no framing, and a content policy that lets
#: the page load only what this server serves (the page works offline, so nothing else is needed).
SECURITY_HEADERS = {
    "Cache-Control": "no-store",
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "no-referrer",
    "Cross-Origin-Resource-Policy": "same-origin",
    "Content-Security-Policy": (
        "default-src 'self'; img-src 'self' blob: data:; connect-src 'self'; worker-src 'self' blob:; "
        "frame-ancestors 'none'; base-uri 'none'; form-action 'none'"
    ),
}

#: The static files' content types by extension (the page, its scripts, styles, images, fonts).
STATIC_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".png": "image/png",
    ".svg": "image/svg+xml",
    ".txt": "text/plain; charset=utf-8",
    ".woff2": "font/woff2",
}


class StudioError(Exception):
    """A request refused: the HTTP status and one line saying why (and what to do)."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status
        self.message = message


@dataclasses.dataclass
class Request:
    """A request that passed the security checks, as a handler receives it: the method, the
    path (no query), the query's parameters, the headers and the body (read in full; at most
    ``Studio.max_upload`` bytes)."""

    method: str
    path: str
    #: The query string's parameters, first value of each.
    query: dict
    headers: object
    body: bytes = b""

    def json(self) -> dict:
        """The body as a JSON object (400 if it is not one)."""
        try:
            value = json.loads(self.body or b"{}")
        except (ValueError, UnicodeDecodeError):
            raise StudioError(400, "the request body is not JSON") from None
        if not isinstance(value, dict):
            raise StudioError(400, "the request body must be a JSON object")
        return value


@dataclasses.dataclass
class Response:
    """A handler's answer: status, body, content type and headers of its own (the security
    headers are added to every answer). ``json``, ``error`` and ``binary`` make the usual ones."""

    status: int = 200
    body: bytes | memoryview = b""
    content_type: str = "application/json"
    headers: dict = dataclasses.field(default_factory=dict)

    @classmethod
    def json(cls, value, status: int = 200, **headers):
        """``value`` as JSON (NaN and infinities refused: they are not JSON)."""
        return cls(status, json.dumps(value, allow_nan=False).encode(), "application/json", dict(headers))

    @classmethod
    def error(cls, status: int, message: str):
        """A refusal: ``{"error": message}`` with ``status``."""
        return cls.json({"error": message}, status)

    @classmethod
    def binary(cls, data, **headers):
        """Raw bytes (an array's, C order); ``headers`` as ``X_Width=…`` → ``X-Width: …``."""
        if isinstance(data, np.ndarray):  # sent from the array's memory, not copied (16 MB at 2048²)
            body = np.ascontiguousarray(data).data.cast("B")
        else:
            body = bytes(data)
        named = {key.replace("_", "-"): str(value) for key, value in headers.items()}
        return cls(200, body, "application/octet-stream", named)


#: (METHOD, PATH) → handler; filled by the API modules, which the package imports
#: (``normaltools/studio/__init__.py``).
ROUTES: dict[tuple[str, str], Callable[[Studio, Request], Response]] = {}


def route(method: str, path: str):
    """Decorator: ``handler(studio, request) -> Response`` answers ``METHOD PATH`` (HEAD as GET)."""

    def register(handler):
        ROUTES[(method, path)] = handler
        return handler

    return register


@dataclasses.dataclass
class Document:
    """Something the page works on: a file the user named or uploaded, or a result computed here.

    ``kind`` is "height", "normal" or "mesh"; ``pixels`` the image as read (float32, (H, W, C)),
    ``mesh`` a ``frames.Mesh``; ``path`` the file it came from (None for a computed result);
    ``details`` whatever the API keeps with it (the options that made it, a report).
    """

    id: str
    name: str
    kind: str
    source: str
    path: Path | None = None
    pixels: np.ndarray | None = None
    mesh: Any = None  # a frames.Mesh
    details: dict = dataclasses.field(default_factory=dict)

    def describe(self) -> dict:
        described: dict[str, object] = {"id": self.id, "name": self.name, "kind": self.kind, "source": self.source}
        if self.pixels is not None:
            described.update(width=int(self.pixels.shape[1]), height=int(self.pixels.shape[0]))
            described["channels"] = int(self.pixels.shape[2])
        if self.mesh is not None:
            mesh = getattr(self.mesh, "mesh", self.mesh)  # an io.MeshFile holds a frames.Mesh
            described["triangles"] = int(mesh.triangle_count)
        return described


def guess_kind(pixels) -> str:
    """ "height" for a grey image (one channel, or colour channels all equal), else "normal"."""
    if pixels.shape[2] < 3:
        return "height"
    rgb = pixels[:, :, :3]
    return (
        "height"
        if np.array_equal(rgb[:, :, 0], rgb[:, :, 1]) and np.array_equal(rgb[:, :, 1], rgb[:, :, 2])
        else "normal"
    )


def open_file(studio: Studio, path: Path, *, source: str, name: str | None = None, kind: str | None = None) -> Document:
    """Read a file the user named or uploaded into a document (an error names the file).

    ``kind`` ("height" or "normal") overrides the guess for an image."""
    from ..io import read_image
    from ..io.mesh import MESH_FORMATS, read_mesh

    name = name or path.name
    suffix = Path(name).suffix.lower()
    if suffix in MESH_FORMATS:
        return studio.add_document(name, "mesh", source, path=path, mesh=read_mesh(path))
    if kind not in (None, "height", "normal"):
        raise StudioError(400, f"kind must be height or normal, not {kind!r}")
    if suffix in (".dds", ".ktx2"):
        return _open_texture(studio, path, source=source, name=name)
    pixels = read_image(path)
    return studio.add_document(name, kind or guess_kind(pixels), source, path=path, pixels=pixels)


def _open_texture(studio: Studio, path: Path, *, source: str, name: str) -> Document:
    """A DDS or KTX2 file as ``convert`` reads it: level 0 decoded. A normal texture is kept as
    its float normals (exports start from them, as ``convert`` does) and float codes
    n/2 + 1/2 (what the page shows); a one-channel texture as float heights."""
    from ..blocks import decode_texture
    from ..errors import InvalidDataError
    from ..io import read_texture

    texture = read_texture(path)
    if texture.cube:
        raise InvalidDataError(f"{name}: a cube map, not a normal map or one channel")
    decoded = np.asarray(
        decode_texture(texture.levels[0], format=texture.format, height=texture.height, width=texture.width),
        dtype=np.float32,
    )
    if decoded.ndim == 2:
        return studio.add_document(name, "height", source, path=path, pixels=decoded[:, :, None])
    codes = (decoded * np.float32(0.5) + np.float32(0.5)).astype(np.float32)
    return studio.add_document(name, "normal", source, path=path, pixels=codes, details={"normals": decoded})


class Studio:
    """One studio session: the server on 127.0.0.1, its token, private folder and documents.

    Parameters
    ----------
    files : sequence of path-like
        Files the user named (height maps, normal maps, meshes); opened now, so a bad one is an
        error before the server starts.
    port : int
        0 (default) picks a free port.
    max_upload : int
        Largest request body in bytes.
    backend : {"auto", "opencl", "numpy"}, optional
        For every computation.

    Notes
    -----
    Use as a context manager, or call ``close()``: it stops the server and removes the folder.
    ``start()`` serves from a background thread; ``serve_forever()`` from the calling one. Both
    compile the kernels the page uses first in the background (``warm_up``).
    """

    def __init__(self, files=(), *, port: int = 0, max_upload: int = DEFAULT_MAX_UPLOAD, backend=None):
        if not 0 <= int(port) <= 65535:
            raise UsageError(f"--port must lie in 0..65535, not {port}")
        if int(max_upload) < 1:
            raise UsageError(f"the upload limit must be at least 1 byte, not {max_upload}")
        self.token = secrets.token_urlsafe(32)
        self.max_upload = int(max_upload)
        self.backend = backend
        self.documents: dict[str, Document] = {}
        self.lock = threading.RLock()
        #: One computation at a time: the OpenCL queue is shared, and two cores gain nothing from more.
        self.compute_lock = threading.Lock()
        self._counter = 0
        self.folder = Path(tempfile.mkdtemp(prefix="normaltools-studio-"))  # mode 0700
        self._httpd = None
        self._thread = None
        self._warm: threading.Thread | None = None
        try:
            for path in files:
                open_file(self, Path(path), source="named")
            try:
                self._httpd = _Server((HOST, int(port)), _Handler)
            except OSError as error:
                raise UsageError(f"cannot listen on {HOST}:{port}: {error.strerror or error}") from None
            self._httpd.studio = self
        except BaseException:
            shutil.rmtree(self.folder, ignore_errors=True)
            raise
        self.port = int(self._httpd.server_address[1])

    @property
    def origins(self) -> tuple[str, ...]:
        return (f"http://{HOST}:{self.port}", f"http://localhost:{self.port}")

    @property
    def url(self) -> str:
        """The page's address, token included."""
        return f"http://{HOST}:{self.port}/?token={self.token}"

    @property
    def cookie_name(self) -> str:
        return f"normaltools-studio-{self.port}"

    def serve_forever(self):
        assert self._httpd is not None
        self.warm_up()
        self._httpd.serve_forever(poll_interval=0.2)

    def warm_up(self) -> threading.Thread:
        """Compile the kernels the page uses first (height → normal's, for 8-bit, 16-bit and float
        heights) in a background thread, under ``compute_lock``: the first slider move then does
        not wait for the device compiler (≈ 1 s). A failure is logged, never raised: the request
        that needs the kernel reports it."""
        with self.lock:
            if self._warm is None:
                warm = threading.Thread(target=self._compile, name="normaltools-studio-warm-up", daemon=True)
                warm.start()
                self._warm = warm
            return self._warm

    def _compile(self):
        from ..height import height_to_normal_map

        try:
            for dtype in (np.uint8, np.uint16, np.float32):
                with self.compute_lock:
                    if self._httpd is None:  # closed meanwhile
                        return
                    height_to_normal_map(np.zeros((8, 8, 1), dtype), alpha=True, bits=8, backend=self.backend)
        except Exception:  # noqa: BLE001 (the request that needs the kernel says why)
            log.debug("studio: warming up the kernels failed", exc_info=True)

    def start(self) -> Studio:
        """Serve from a background thread (tests, notebooks); returns self."""
        self._thread = threading.Thread(target=self.serve_forever, name="normaltools-studio", daemon=True)
        self._thread.start()
        return self

    def close(self):
        """Stop serving and remove the private folder (uploads, downloads)."""
        if self._httpd is not None:
            if self._thread is not None:
                self._httpd.shutdown()
                self._thread.join()
            self._httpd.server_close()
            self._httpd = None
        if self._warm is not None and self._warm is not threading.current_thread():
            self._warm.join(timeout=30)  # a device compile is not cut off at exit
        shutil.rmtree(self.folder, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # documents

    def add_document(self, name: str, kind: str, source: str, **fields) -> Document:
        with self.lock:
            self._counter += 1
            document = Document(f"d{self._counter}", name, kind, source, **fields)
            self.documents[document.id] = document
            return document

    def result_document(
        self, name: str, kind: str, pixels, source: Document, options: dict, *, operation: str | None = None
    ) -> Document:
        """The result of an operation on ``source``: one document per (source, operation) (the
        operation defaults to ``kind``), replaced by the next call (a slider's every move does not
        pile up documents)."""
        with self.lock:
            key = f"{source.id}:{operation or kind}"
            for document in self.documents.values():
                if document.details.get("result_of") == key:
                    document.name, document.pixels = name, pixels
                    document.details.update(options=dict(options))
                    return document
            return self.add_document(
                name, kind, "computed", pixels=pixels, details={"result_of": key, "options": dict(options)}
            )

    def document(self, identifier, kind: str | None = None) -> Document:
        with self.lock:
            document = self.documents.get(str(identifier))
        if document is None:
            raise StudioError(404, f"no document {identifier!r} in this session")
        if kind is not None and document.kind != kind:
            raise StudioError(400, f"{document.name} is a {document.kind}, not a {kind}")
        return document

    def private_path(self, name: str) -> Path:
        """A fresh path in the private folder ending in ``name``'s (sanitized) file name."""
        safe = re.sub(r"[^A-Za-z0-9._-]", "_", Path(str(name)).name)[-100:].lstrip(".") or "file"
        with self.lock:
            self._counter += 1
            return self.folder / f"{self._counter}-{safe}"

    # security

    def refusal(self, method: str, query: dict, headers) -> tuple[int, str] | None:
        """Why a request is refused, or None: Host, Origin, fetch site, then the token."""
        host = headers.get("Host")
        allowed_hosts = {origin.partition("//")[2] for origin in self.origins}
        if host not in allowed_hosts:
            return 403, f"Host {host!r} is not this studio's address ({HOST}:{self.port}); open the URL it printed"
        origin = headers.get("Origin")
        if origin is not None and origin not in self.origins:
            return 403, f"requests from {origin} are not accepted; the studio answers only its own page"
        if headers.get("Sec-Fetch-Site") == "cross-site":
            return 403, "cross-site requests are not accepted"
        header_token = headers.get("X-Studio-Token")
        if method not in ("GET", "HEAD"):
            # a header no other site can send without this server's consent (which it never gives)
            if not _same(header_token, self.token):
                return 403, "this request needs the session's token in the X-Studio-Token header"
            return None
        candidates = [query.get("token"), header_token, _cookie(headers, self.cookie_name)]
        if not any(_same(candidate, self.token) for candidate in candidates):
            return 403, "this studio needs its token: open the full URL it printed (with ?token=...)"
        return None


def _same(candidate, token) -> bool:
    return isinstance(candidate, str) and hmac.compare_digest(candidate.encode(), token.encode())


def _cookie(headers, name):
    raw = headers.get("Cookie")
    if not raw:
        return None
    cookies = http.cookies.SimpleCookie()
    try:
        cookies.load(raw)
    except http.cookies.CookieError:
        return None
    morsel = cookies.get(name)
    return morsel.value if morsel is not None else None


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = False
    studio: Studio


def static_files() -> dict[str, Traversable]:
    """The page's files: name → resource (the only names the server serves)."""
    folder = resources.files(__package__ or "normaltools.studio") / "static"
    return {entry.name: entry for entry in folder.iterdir() if entry.is_file() and not entry.name.startswith(".")}


class _Handler(BaseHTTPRequestHandler):
    server_version = "normaltools-studio"
    sys_version = ""
    protocol_version = "HTTP/1.1"
    server: _Server

    def do_GET(self):
        self._handle("GET")

    def do_HEAD(self):
        self._handle("HEAD")

    def do_POST(self):
        self._handle("POST")

    def do_PUT(self):
        self._handle("PUT")

    def do_DELETE(self):
        self._handle("DELETE")

    def do_OPTIONS(self):  # a CORS preflight: never granted
        self._handle("OPTIONS")

    def log_message(self, format, *args):
        log.debug("%s %s", self.address_string(), format % args)

    def _handle(self, method: str):
        studio = self.server.studio
        url = urlsplit(self.path)
        query = {key: values[0] for key, values in parse_qs(url.query, keep_blank_values=True).items()}
        refused = studio.refusal(method, query, self.headers)
        if refused is not None:
            self._discard_body()
            self._send(Response.error(*refused), method)
            return
        body = b""
        if method in ("POST", "PUT"):
            length = self.headers.get("Content-Length")
            if length is None or not length.isdigit():
                self.close_connection = True
                self._send(Response.error(411, "a request body needs a Content-Length"), method)
                return
            if int(length) > studio.max_upload:
                self.close_connection = True  # the body is not read
                limit = studio.max_upload / 2**20
                self._send(
                    Response.error(
                        413,
                        f"{int(length):,} bytes is more than the upload limit ({limit:g} MiB; "
                        "start the studio with a larger --max-upload)",
                    ),
                    method,
                )
                return
            body = self.rfile.read(int(length))
        request = Request(method, url.path, query, self.headers, body)
        self._send(self._answer(studio, request), method)

    def _answer(self, studio: Studio, request: Request) -> Response:
        if request.method in ("GET", "HEAD") and (request.path == "/" or request.path.startswith("/static/")):
            return self._static(studio, request)
        handler = ROUTES.get((request.method if request.method != "HEAD" else "GET", request.path))
        if handler is None:
            if any(path == request.path for _, path in ROUTES):
                return Response.error(405, f"{request.method} is not accepted on {request.path}")
            return Response.error(404, f"no such address: {request.path}")
        try:
            return handler(studio, request)
        except StudioError as error:
            return Response.error(error.status, error.message)
        except NormaltoolsError as error:
            return Response.error(400, str(error))
        except Exception as error:  # a bug: one line to the page, the traceback to the log
            from ..native import one_line

            log.exception("studio: %s %s failed", request.method, request.path)
            return Response.error(500, f"internal error: {type(error).__name__}: {one_line(error)}")

    def _static(self, studio: Studio, request: Request) -> Response:
        name = "index.html" if request.path == "/" else request.path[len("/static/") :]
        entry = static_files().get(name)
        if entry is None:
            return Response.error(404, f"no such file: {request.path}")
        suffix = Path(name).suffix
        response = Response(200, entry.read_bytes(), STATIC_TYPES.get(suffix, "application/octet-stream"))
        if request.path == "/":
            cookie = f"{studio.cookie_name}={studio.token}; Path=/; HttpOnly; SameSite=Strict"
            response.headers["Set-Cookie"] = cookie
        return response

    def _discard_body(self):
        length = self.headers.get("Content-Length")
        if length and length.isdigit() and int(length) <= 65536:
            self.rfile.read(int(length))
        elif length:
            self.close_connection = True

    def _send(self, response: Response, method: str):
        try:
            self.send_response(response.status)
            self.send_header("Content-Type", response.content_type)
            self.send_header("Content-Length", str(len(response.body)))
            for key, value in {**SECURITY_HEADERS, **response.headers}.items():
                self.send_header(key, value)
            if self.close_connection:
                self.send_header("Connection", "close")
            self.end_headers()
            if method != "HEAD":
                self.wfile.write(response.body)
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True
