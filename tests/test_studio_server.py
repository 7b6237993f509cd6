"""The studio's server without a browser: one test per security rule (docs/studio.md,
"Security"), each of which fails when its rule is taken out of ``server.py`` / ``api.py``, and
the image API against the commands it stands for (each result equal to the command's file).

Requests go through ``http.client`` to ``Studio(...).start()`` on a free port, so every header
(Host, Origin, Cookie, Sec-Fetch-Site) is the test's own.
"""

from __future__ import annotations

import http.client
import json
import os
import re
import signal
import socket
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from normaltools import decode_texture, height_to_normal_map, read_image, read_texture, write_image, write_mesh
from normaltools.cli.main import main
from normaltools.studio import Studio
from normaltools.studio import server as studio_server

# helpers


def request(studio, method, path, body=None, *, token="header", headers=None, timeout=30):
    """(status, headers, body) of one request; ``token``: "header", "query", "cookie", None or
    a wrong token string (sent in the header)."""
    headers = dict(headers or {})
    if token == "header":
        headers["X-Studio-Token"] = studio.token
    elif token == "query":
        path += ("&" if "?" in path else "?") + f"token={studio.token}"
    elif token == "cookie":
        headers["Cookie"] = f"{studio.cookie_name}={studio.token}"
    elif token is not None:
        headers["X-Studio-Token"] = token
    if isinstance(body, dict):
        body = json.dumps(body).encode()
    connection = http.client.HTTPConnection("127.0.0.1", studio.port, timeout=timeout)
    try:
        connection.request(method, path, body=body, headers=headers)
        response = connection.getresponse()
        return response.status, dict(response.getheaders()), response.read()
    finally:
        connection.close()


def call(studio, path, body=None, **options):
    """A POST (with ``body``) or GET that must succeed: its (headers, body)."""
    status, headers, data = request(studio, "POST" if body is not None else "GET", path, body, **options)
    assert status == 200, data
    return headers, data


def rgba(headers, data) -> np.ndarray:
    assert headers["X-Format"] == "rgba8" and headers["X-Channels"] == "4"
    return np.frombuffer(data, np.uint8).reshape(int(headers["X-Height"]), int(headers["X-Width"]), 4)


def same_file(path, reference) -> bool:
    """Byte for byte, but for an EXR's ``capDate``: OpenEXR stamps the time of writing (to the
    second), so two writes a second apart differ there and nowhere else."""
    stamp = re.compile(rb"(capDate\x00string\x00....)\d{4}:\d\d:\d\d \d\d:\d\d:\d\d", re.DOTALL)

    def unstamped(data: bytes) -> bytes:
        return stamp.sub(rb"\1YYYY:MM:DD hh:mm:ss", data, count=1)

    return unstamped(Path(path).read_bytes()) == unstamped(Path(reference).read_bytes())


def one_line_error(status, data, expected_status):
    assert status == expected_status, data
    message = json.loads(data)["error"]
    assert message and "\n" not in message
    return message


def refused(studio, method, path, body=None, **options):
    status, _, data = request(studio, method, path, body, **options)
    return one_line_error(status, data, 403)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A height map (16-bit, odd size), an OpenGL normal map and a DirectX one made by the CLI."""
    folder = tmp_path_factory.mktemp("studio-files")
    rows, cols = np.mgrid[0:37, 0:45]
    height = (np.sin(2 * np.pi * cols / 15) * np.cos(2 * np.pi * rows / 37) + 1) / 2
    height_png = write_image(folder / "bump.png", np.rint(height * 65535).astype(np.uint16)[:, :, None])
    normal_png = folder / "bump_normal.png"
    assert main(["height2normal", str(height_png), str(normal_png), "--strength", "3", "-q"]) == 0
    detail = write_image(
        folder / "detail.png",
        height_to_normal_map(np.random.default_rng(1).random((12, 10)).astype(np.float32), strength=2),
    )
    directx = folder / "bump_dx.png"
    assert main(["height2normal", str(height_png), str(directx), "--y", "directx", "--strength", "3", "-q"]) == 0
    return {"height": height_png, "normal": normal_png, "detail": detail, "directx": directx, "folder": folder}


@pytest.fixture(scope="module")
def studio(files):
    with Studio([files["height"], files["normal"], files["detail"], files["directx"]]).start() as running:
        # the kernels it compiles at start, done before a test runs: a build's notes are caught
        # with warnings.catch_warnings, which is not thread-safe against pytest's own
        running.warm_up().join()
        yield running


def ids(studio) -> dict:
    """name → id of the named files."""
    return {document.name: document.id for document in studio.documents.values() if document.source == "named"}


# security: one test per rule


def test_listens_on_127_0_0_1_only(studio):
    assert studio_server.HOST == "127.0.0.1"
    assert studio._httpd.server_address[0] == "127.0.0.1"
    # another loopback address reaches a server on 0.0.0.0, not one on 127.0.0.1
    probe = socket.socket()
    probe.settimeout(2)
    with pytest.raises(OSError):
        probe.connect(("127.0.0.2", studio.port))
    probe.close()


def test_no_token_or_a_wrong_token_is_refused_everywhere(studio):
    for path in (
        "/",
        "/static/studio.js",
        "/static/index.html",
        "/api/state",
        f"/api/texels?id={ids(studio)['bump.png']}",
    ):
        refused(studio, "GET", path, token=None)
        refused(studio, "GET", path, token="x" * 43)
        refused(studio, "GET", path + ("&" if "?" in path else "?") + "token=wrong", token=None)
    refused(studio, "POST", "/api/height2normal", {"id": ids(studio)["bump.png"]}, token=None)
    refused(studio, "POST", "/api/height2normal", {"id": ids(studio)["bump.png"]}, token="wrong")
    refused(studio, "GET", "/", token=None, headers={"Cookie": f"{studio.cookie_name}=wrong"})


def test_token_in_query_header_or_cookie_is_accepted_for_get(studio):
    for token in ("query", "header", "cookie"):
        for path in ("/", "/static/studio.js", "/api/state"):
            status, _, data = request(studio, "GET", path, token=token)
            assert status == 200, (token, path, data)
    _, headers, _ = request(studio, "GET", "/", token="query")  # the page sets the session cookie
    assert (
        f"{studio.cookie_name}={studio.token}" in headers["Set-Cookie"] and "SameSite=Strict" in headers["Set-Cookie"]
    )


def test_state_changes_need_the_header_token(studio):
    body = {"id": ids(studio)["bump.png"]}
    message = refused(studio, "POST", "/api/height2normal", body, token="cookie")  # what a forged form sends
    assert "X-Studio-Token" in message
    refused(studio, "POST", "/api/height2normal", body, token="query")
    refused(studio, "POST", "/api/upload?name=x.png", b"x", token="cookie")
    assert request(studio, "POST", "/api/height2normal", body, token="header")[0] == 200


def test_a_foreign_host_is_refused(studio):
    for host in (f"evil.example:{studio.port}", "evil.example", f"127.0.0.1:{studio.port + 1}", ""):
        message = refused(studio, "GET", "/api/state", headers={"Host": host})
        assert "Host" in message
    assert request(studio, "GET", "/api/state", headers={"Host": f"localhost:{studio.port}"})[0] == 200


def test_a_foreign_origin_is_refused(studio):
    for origin in (
        "http://evil.example",
        "null",
        f"http://127.0.0.1:{studio.port + 1}",
        f"https://127.0.0.1:{studio.port}",
    ):
        refused(studio, "GET", "/api/state", headers={"Origin": origin})
        refused(studio, "POST", "/api/height2normal", {"id": ids(studio)["bump.png"]}, headers={"Origin": origin})
    own = f"http://127.0.0.1:{studio.port}"
    assert request(studio, "GET", "/api/state", headers={"Origin": own})[0] == 200


def test_cross_site_fetches_are_refused(studio):
    refused(studio, "GET", "/api/state", headers={"Sec-Fetch-Site": "cross-site"})
    refused(
        studio, "POST", "/api/height2normal", {"id": ids(studio)["bump.png"]}, headers={"Sec-Fetch-Site": "cross-site"}
    )
    assert request(studio, "GET", "/api/state", headers={"Sec-Fetch-Site": "same-origin"})[0] == 200


def test_no_answer_ever_grants_cors(studio):
    preflight = {
        "Origin": "http://evil.example",
        "Access-Control-Request-Method": "POST",
        "Access-Control-Request-Headers": "x-studio-token",
    }
    answers = [
        request(studio, "OPTIONS", "/api/height2normal", token=None, headers=preflight),
        request(
            studio,
            "OPTIONS",
            "/api/upload",
            token="header",
            headers={**preflight, "Origin": f"http://127.0.0.1:{studio.port}"},
        ),
        request(studio, "GET", "/api/state", headers={"Origin": f"http://127.0.0.1:{studio.port}"}),
        request(studio, "GET", "/", token="query"),
        request(studio, "GET", "/api/state", token=None),
    ]
    assert answers[0][0] == 403 and answers[1][0] != 200
    for _, headers, _ in answers:
        assert not any(name.lower().startswith("access-control-") for name in headers), headers


def test_an_upload_over_the_limit_is_refused_before_its_body_is_read(files):
    with Studio(max_upload=1000).start() as small:
        connection = socket.create_connection(("127.0.0.1", small.port), timeout=10)
        head = (
            f"POST /api/upload?name=big.png HTTP/1.1\r\nHost: 127.0.0.1:{small.port}\r\n"
            f"X-Studio-Token: {small.token}\r\nContent-Length: {10**9}\r\n\r\n"
        )
        # 100 of the 10⁹ bytes announced: a server reading the body would never answer, and the
        # socket's 10 s timeout would fail the test
        connection.sendall(head.encode() + b"x" * 100)
        answer = connection.recv(65536).decode("latin-1")
        connection.close()
        assert answer.startswith("HTTP/1.1 413"), answer
        assert os.listdir(small.folder) == []
        body = files["height"].read_bytes()
        assert len(body) > 1000
        status, _, data = request(small, "POST", "/api/upload?name=bump.png", body)
        one_line_error(status, data, 413)


def test_uploads_stay_in_the_private_folder_removed_at_close(files, tmp_path, monkeypatch):
    import tempfile

    work, temporary = tmp_path / "work", tmp_path / "tmp"
    work.mkdir()
    temporary.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setattr(tempfile, "tempdir", str(temporary))  # the private folder goes in here
    with Studio().start() as session:
        folder = Path(session.folder)
        assert stat.S_IMODE(folder.stat().st_mode) == 0o700
        for name in ("../../escape.png", "/tmp/escape.png", "sub/dir/escape.png"):
            headers, data = call(session, f"/api/upload?name={name}", files["normal"].read_bytes())
            assert json.loads(data)["name"] == "escape.png"
        kept = list(folder.iterdir())
        assert len(kept) == 3 and all(path.parent == folder for path in kept)
        assert all(stat.S_IMODE(path.stat().st_mode) == 0o600 for path in kept)
        assert folder.parent == temporary and list(work.iterdir()) == []
    assert not folder.exists() and list(temporary.iterdir()) == []


def test_no_route_reads_a_path_the_user_did_not_name_or_upload(studio, files):
    secret = files["folder"] / "secret.png"
    write_image(secret, np.full((4, 4, 3), 7, np.uint8))
    for path in (
        "/static/../server.py",
        "/static/%2e%2e/server.py",
        "/static/..%2fserver.py",
        "/static/server.py",
        "/static/" + str(Path(studio_server.__file__)),
        "/static//etc/passwd",
        "/../normaltools/studio/server.py",
        "/api/../../etc/passwd",
    ):
        status, _, data = request(studio, "GET", path)
        assert status == 404, (path, data)
        assert b"import" not in data and b"root:" not in data
    for identifier in ("d999", str(secret), "/etc/passwd", "../d1", "", None):
        status, _, data = request(studio, "GET", f"/api/texels?id={identifier}")
        assert status == 404, (identifier, data)
        for route in ("/api/height2normal", "/api/inspect", "/api/normal2height", "/api/curvature"):
            status, _, data = request(studio, "POST", route, {"id": identifier})
            assert status in (400, 404), (route, data)
    # a path in any field but export's is an unknown option or a missing document, never read
    normal = ids(studio)["bump_normal.png"]
    for route, body in (
        ("/api/height2normal", {"id": ids(studio)["bump.png"], "path": str(secret)}),
        ("/api/blend", {"base": normal, "detail": str(secret)}),
        ("/api/blend", {"base": normal, "detail": normal, "mask": str(secret)}),
        ("/api/fix", {"id": normal, "fix": str(secret)}),
    ):
        status, _, data = request(studio, "POST", route, body)
        assert status in (400, 404), (route, data)
    names = {document.name for document in studio.documents.values()}
    assert "secret.png" not in names


def test_export_writes_only_the_path_asked(studio, tmp_path):
    normal = ids(studio)["bump_normal.png"]
    target = tmp_path / "out.dds"
    call(studio, "/api/export", {"id": normal, "path": str(target), "mips": True})
    assert os.listdir(tmp_path) == ["out.dds"]
    # refused, one line each, nothing written and the file there kept
    before = target.read_bytes()
    refusals = [
        ({"path": str(target)}, 409),  # exists, no overwrite
        ({"path": str(tmp_path / "missing" / "x.png")}, 400),
        ({"path": str(tmp_path / "x.jpg")}, 400),
        ({"path": str(tmp_path / "x.png"), "format": "bc5"}, 400),
        ({"path": str(tmp_path / "x.png"), "bits": "half"}, 400),
        ({"path": str(tmp_path / "x.dds"), "format": "bc4"}, 400),  # one channel, not normals
        ({"path": str(tmp_path / "x.dds"), "unknown": 1}, 400),
        ({"path": ""}, 400),
    ]
    for body, expected in refusals:
        status, _, data = request(studio, "POST", "/api/export", {"id": normal, **body})
        one_line_error(status, data, expected)
    assert os.listdir(tmp_path) == ["out.dds"] and target.read_bytes() == before


def test_export_never_replaces_an_input(studio, files):
    before = {path: path.read_bytes() for path in (files["normal"], files["height"])}
    for path in before:
        status, _, data = request(
            studio, "POST", "/api/export", {"id": ids(studio)["bump_normal.png"], "path": str(path), "overwrite": True}
        )
        assert "input" in one_line_error(status, data, 400)
    assert all(path.read_bytes() == data for path, data in before.items())


def test_the_token_has_at_least_128_bits_from_secrets(monkeypatch):
    calls = []
    real = studio_server.secrets.token_urlsafe

    def recorded(nbytes=None):
        calls.append(nbytes)
        return real(nbytes)

    monkeypatch.setattr(studio_server.secrets, "token_urlsafe", recorded)
    with Studio() as first, Studio() as second:
        assert len(calls) == 2 and all(nbytes is not None and nbytes >= 16 for nbytes in calls)
        for session in (first, second):
            assert len(session.token) * 6 >= 128 and re.fullmatch(r"[A-Za-z0-9_-]+", session.token)
        assert first.token != second.token


# the API against the commands


def test_state_lists_every_choice(studio):
    from normaltools.blocks import TEXTURE_FORMATS
    from normaltools.choices import BLEND_METHODS, BORDERS, CHANNELS, FILTERS, Y_CONVENTIONS

    _, data = call(studio, "/api/state")
    state = json.loads(data)
    assert state["filters"] == list(FILTERS) and state["borders"] == list(BORDERS)
    assert state["channels"] == list(CHANNELS) and state["conventions"] == list(Y_CONVENTIONS)
    assert state["blend_methods"] == list(BLEND_METHODS)
    assert set(state["export"]["images"]) == {"png", "exr", "tif"}
    assert set(state["export"]["texture_formats"]) == set(TEXTURE_FORMATS)
    assert state["export"]["texture_formats"]["bc5"]["containers"] == ["dds", "ktx2"]
    assert {document["name"] for document in state["documents"]} >= {"bump.png", "bump_normal.png"}


def test_state_describes_a_mesh_document(files, tmp_path):
    """A mesh named on the command line (read as an io.MeshFile) is listed with its triangles."""
    from normaltools.render import quad

    path = write_mesh(tmp_path / "quad.obj", quad((0, 0, 0), (1, 0, 0), (0, 1, 0)))
    with Studio([path]).start() as running:
        _, data = call(running, "/api/state")
    (described,) = json.loads(data)["documents"]
    assert (described["name"], described["kind"], described["triangles"]) == ("quad.obj", "mesh", 2)


@pytest.mark.parametrize(
    "options",
    [
        {},
        {
            "strength": 2.5,
            "filter": "sobel5",
            "border": "clamp",
            "y": "directx",
            "channel": "max",
            "invert_height": True,
            "replace_nonfinite": 0.5,
        },
        {"filter": "scharr", "border": "mirror", "strength": 11},
    ],
)
def test_height2normal_equals_the_command_bit_for_bit(studio, files, tmp_path, options):
    flags = []
    for key, value in options.items():
        flag = "--" + key.replace("_", "-")
        flags += [flag] if value is True else [flag, str(value)]
    out = tmp_path / "cli.png"
    assert main(["height2normal", str(files["height"]), str(out), *flags, "-q"]) == 0
    headers, data = call(studio, "/api/height2normal", {"id": ids(studio)["bump.png"], **options})
    texels = rgba(headers, data)
    expected = read_image(out)
    assert expected.dtype == np.uint8 and expected.shape[2] == 3
    np.testing.assert_array_equal(texels[:, :, :3], expected)
    assert (texels[:, :, 3] == 255).all()
    # the result is a document: its texels, and its PNG export is the command's file
    document = headers["X-Document"]
    np.testing.assert_array_equal(rgba(*call(studio, f"/api/texels?id={document}")), texels)
    call(studio, "/api/export", {"id": document, "path": str(tmp_path / "studio.png")})
    assert (tmp_path / "studio.png").read_bytes() == out.read_bytes()


def test_height2normal_refuses_bad_options_in_one_line(studio):
    height = ids(studio)["bump.png"]
    for body in ({"filter": "nope"}, {"strength": "x"}, {"border": 3}, {"colour": "red"}, {"y": "up"}):
        status, _, data = request(studio, "POST", "/api/height2normal", {"id": height, **body})
        one_line_error(status, data, 400)
    status, _, data = request(studio, "POST", "/api/height2normal", {"id": ids(studio)["bump_normal.png"]})
    one_line_error(status, data, 400)  # a normal map is not a height


def test_texels_of_files(studio, files):
    height = read_image(files["height"])[:, :, 0]
    grey = rgba(*call(studio, f"/api/texels?id={ids(studio)['bump.png']}"))
    expected = np.rint(height.astype(np.float64) / 65535 * 255).astype(np.uint8)
    np.testing.assert_array_equal(grey[:, :, 0], expected)
    assert (grey[:, :, 0] == grey[:, :, 1]).all() and (grey[:, :, 2] == grey[:, :, 0]).all()
    normal = rgba(*call(studio, f"/api/texels?id={ids(studio)['bump_normal.png']}"))
    np.testing.assert_array_equal(normal[:, :, :3], read_image(files["normal"]))


def test_inspect_reports_as_the_command_and_fixes_as_inspect_fix(studio, files, tmp_path, capsys):
    directx = ids(studio)["bump_dx.png"]
    _, data = call(studio, "/api/inspect", {"id": directx})
    answer = json.loads(data)
    assert main(["inspect", str(files["directx"]), "--json"]) == 0
    assert answer["report"] == json.loads(capsys.readouterr().out)
    assert answer["report"]["convention"]["verdict"] == "directx"
    offered = {fix["fix"] for fix in answer["fixes"]}
    assert {"repair", "flip-green", "renormalize"} <= offered and "undo-srgb" not in offered
    for fix, flags in (("repair", []), ("repair-directx", ["--fix-y", "directx"])):
        out = tmp_path / f"{fix}.png"
        assert main(["inspect", str(files["directx"]), "--fix", str(out), *flags]) == 0
        fixed = fixed_texels(studio, directx, fix)
        np.testing.assert_array_equal(fixed[:, :, :3], read_image(out))
    # flipping the DirectX map's green gives the OpenGL map (both from one height, 8-bit codes:
    # 255 − g and the OpenGL code differ by rounding at most)
    flipped = fixed_texels(studio, directx, "flip-green")[:, :, :3].astype(int)
    assert np.abs(flipped - read_image(files["normal"]).astype(int)).max() <= 1
    status, _, data = request(studio, "POST", "/api/fix", {"id": directx, "fix": "sharpen"})
    one_line_error(status, data, 400)


def fixed_texels(studio, identifier, fix):
    """/api/fix's new document (kind normal, its name), then its texels by /api/texels."""
    _, data = call(studio, "/api/fix", {"id": identifier, "fix": fix})
    document = json.loads(data)
    assert document["kind"] == "normal" and document["fix"] == fix and document["id"] != identifier
    return rgba(*call(studio, f"/api/texels?id={document['id']}"))


def test_blend_normal2height_and_curvature_equal_their_commands(studio, files, tmp_path):
    normal, detail = ids(studio)["bump_normal.png"], ids(studio)["detail.png"]
    base_file, detail_file = str(files["normal"]), str(files["detail"])

    out = tmp_path / "blend.png"
    assert (
        main(
            [
                "blend",
                base_file,
                detail_file,
                str(out),
                "--method",
                "whiteout",
                "--strength",
                "0.7",
                "--tile",
                "3",
                "2",
                "-q",
            ]
        )
        == 0
    )
    body = {"base": normal, "detail": detail, "method": "whiteout", "strength": 0.7, "tile": [3, 2]}
    np.testing.assert_array_equal(rgba(*call(studio, "/api/blend", body))[:, :, :3], read_image(out))
    assert main(["blend", base_file, detail_file, str(out), "--tile", "4", "4", "--overwrite", "-q"]) == 0
    body = {"base": normal, "detail": detail, "tile": 4}  # one number: both ways
    np.testing.assert_array_equal(rgba(*call(studio, "/api/blend", body))[:, :, :3], read_image(out))

    exr, png = tmp_path / "height.exr", tmp_path / "height.png"
    flags = ["--strength", "3", "--border", "reflect", "--filter", "sobel3", "-q"]
    assert main(["normal2height", base_file, str(exr), *flags]) == 0
    assert main(["normal2height", base_file, str(png), *flags]) == 0
    headers, data = call(
        studio, "/api/normal2height", {"id": normal, "strength": 3, "border": "reflect", "filter": "sobel3"}
    )
    codes = read_image(png)[:, :, 0]
    np.testing.assert_array_equal(rgba(headers, data)[:, :, 0], np.rint(codes / 257).astype(np.uint8))
    kept = headers["X-Document"]
    for name, reference in (("studio.exr", exr), ("studio.png", png)):
        call(studio, "/api/export", {"id": kept, "path": str(tmp_path / name)})
        np.testing.assert_array_equal(read_image(tmp_path / name), read_image(reference))

    mask, raw = tmp_path / "curvature.png", tmp_path / "curvature.exr"
    flags = ["--scales", "1", "3", "--gain", "6", "--border", "reflect"]
    assert main(["curvature", base_file, str(mask), *flags, "-q"]) == 0
    assert main(["curvature", base_file, str(raw), *flags, "-q"]) == 0
    headers, data = call(studio, "/api/curvature", {"id": normal, "scales": [1, 3], "gain": 6, "border": "reflect"})
    np.testing.assert_array_equal(rgba(headers, data)[:, :, 0], read_image(mask)[:, :, 0])
    call(studio, "/api/export", {"id": headers["X-Document"], "path": str(tmp_path / "studio_curvature.exr")})
    np.testing.assert_array_equal(read_image(tmp_path / "studio_curvature.exr"), read_image(raw))


@pytest.mark.parametrize(
    "flags, options",
    [
        ([], {}),
        (
            ["--mip-filter", "kaiser", "--border", "clamp", "--quality", "fast"],
            {"mip_filter": "kaiser", "border": "clamp", "quality": "fast"},
        ),
    ],
)
def test_a_bc5_dds_with_mips_equals_convert(studio, files, tmp_path, flags, options):
    reference = tmp_path / "convert.dds"
    assert main(["convert", str(files["normal"]), str(reference), "--mips", *flags, "-q"]) == 0
    exported = tmp_path / "studio.dds"
    _, data = call(
        studio,
        "/api/export",
        {"id": ids(studio)["bump_normal.png"], "path": str(exported), "format": "bc5", "mips": True, **options},
    )
    assert json.loads(data)["path"] == str(exported)
    texture, expected = read_texture(exported), read_texture(reference)
    assert texture.format == "bc5" and len(texture.levels) == 6  # 45 × 37 down to 1 × 1
    for level, (ours, theirs) in enumerate(zip(texture.levels, expected.levels)):
        height, width = max(37 >> level, 1), max(45 >> level, 1)
        decoded = decode_texture(ours, format="bc5", height=height, width=width)
        np.testing.assert_array_equal(decoded, decode_texture(theirs, format="bc5", height=height, width=width))
    assert exported.read_bytes() == reference.read_bytes()
    # level 0 is the map itself, to BC5's precision (8 levels per channel and block: half a step
    # of a block's range, at most 1/7 here)
    normals = decode_texture(texture.levels[0], format="bc5", height=37, width=45)
    stored = read_image(files["normal"]).astype(np.float64) / 255 * 2 - 1
    assert np.abs(normals[:, :, :2] - stored[:, :, :2]).max() < 1 / 14


def test_download_sends_the_bytes_export_writes(studio, tmp_path):
    normal = ids(studio)["bump_normal.png"]
    call(studio, "/api/export", {"id": normal, "path": str(tmp_path / "a.ktx2"), "format": "bc5", "mips": True})
    headers, data = call(studio, f"/api/download?id={normal}&format=bc5&container=ktx2&mips=1")
    assert data == (tmp_path / "a.ktx2").read_bytes()
    assert call(studio, f"/api/download?id={normal}&format=ktx2&block=bc5&mips=1")[1] == data
    assert headers["Content-Disposition"] == 'attachment; filename="bump_normal.ktx2"'
    call(studio, "/api/export", {"id": normal, "path": str(tmp_path / "b.png"), "bits": 16})
    _, data = call(studio, f"/api/download?id={normal}&format=png&bits=16")
    assert data == (tmp_path / "b.png").read_bytes()
    assert [path for path in Path(studio.folder).iterdir() if path.name.endswith((".ktx2", ".png"))] == []


def test_an_upload_that_is_no_image_or_mesh_is_refused_and_not_kept(files):
    with Studio().start() as session:
        for name, body in (
            ("junk.png", b"not a png"),
            ("junk", b"\x00" * 64),
            ("mesh.obj", b"v 1 2\nf 1 2 9\n"),
            ("m.glb", b"glTF"),
        ):
            status, _, data = request(session, "POST", f"/api/upload?name={name}", body)
            message = one_line_error(status, data, 400)
            assert message.startswith(Path(name).name) and str(session.folder) not in message
        assert os.listdir(session.folder) == [] and session.documents == {}
        headers, data = call(session, "/api/upload?name=bump.png&kind=normal", files["height"].read_bytes())
        assert json.loads(data)["kind"] == "normal"


# the command


def test_the_command_closes_cleanly_on_sigterm_and_ctrl_c(files, tmp_path):
    environment = {**os.environ, "TMPDIR": str(tmp_path)}
    for stop in (signal.SIGTERM, signal.SIGINT):
        process = subprocess.Popen(
            [sys.executable, "-m", "normaltools", "studio", "--no-browser", str(files["normal"])],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=environment,
            cwd=tmp_path,  # not the checkout, whose normaltools/ would shadow the installed package
            # Ctrl-C as a terminal sends it, even where this test runs with SIGINT ignored (a
            # background job of a non-interactive shell): Python turns it into KeyboardInterrupt
            # only when it starts with the default action
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        try:
            line = process.stdout.readline()
            address = re.search(r"http://127\.0\.0\.1:(\d+)/\?token=([A-Za-z0-9_-]+)", line)
            if address is None:
                process.kill()
                pytest.fail(f"no address printed: {line!r}; stderr: {process.communicate()[1][-2000:]}")
            port, token = address.groups()
            folders = [path for path in tmp_path.iterdir() if path.name.startswith("normaltools-studio-")]
            assert len(folders) == 1
            connection = http.client.HTTPConnection("127.0.0.1", int(port), timeout=10)
            connection.request(
                "POST", "/api/upload?name=x.png", body=files["normal"].read_bytes(), headers={"X-Studio-Token": token}
            )
            assert connection.getresponse().status == 200
            connection.close()
            assert len(list(folders[0].iterdir())) == 1
            process.send_signal(stop)
            _, error = process.communicate(timeout=30)
        finally:
            process.kill() if process.poll() is None else None
        assert process.returncode == 0, error
        assert "stopped" in error
        assert not folders[0].exists()


def test_the_command_refuses_a_bad_file_or_a_busy_port_in_one_line(files, tmp_path, capsys):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"junk")
    environment_folder = list(Path(os.environ.get("TMPDIR", "/tmp")).glob("normaltools-studio-*"))
    assert main(["studio", "--no-browser", str(bad)]) == 1
    error = capsys.readouterr().err.strip()
    assert error.startswith("normaltools studio: error: ") and str(bad) in error and "\n" not in error
    assert main(["studio", "--no-browser", str(tmp_path / "missing.png")]) == 1
    assert "\n" not in capsys.readouterr().err.strip()
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        assert main(["studio", "--no-browser", "--port", str(busy.getsockname()[1])]) == 2
        error = capsys.readouterr().err.strip()
        assert "cannot listen" in error and "\n" not in error
    assert list(Path(os.environ.get("TMPDIR", "/tmp")).glob("normaltools-studio-*")) == environment_folder


def test_a_height2normal_result_exports_what_the_command_writes(studio, files, tmp_path):
    """A map made from a height is written from the height, as the command writes it: a GPU
    texture from the float normals (not from the 8-bit codes), 16 bits at 16 bits."""
    options = {"strength": 5, "border": "clamp", "filter": "sobel5"}
    flags = ["--strength", "5", "--border", "clamp", "--filter", "sobel5", "-q"]
    headers, _ = call(studio, "/api/height2normal", {"id": ids(studio)["bump.png"], **options})
    document = headers["X-Document"]
    for name, more, export in (
        ("a.ktx2", ["--mips", "--format", "bc5s"], {"mips": True, "format": "bc5s"}),
        ("a16.png", ["--bits", "16"], {"bits": "16"}),
        ("a.exr", ["--bits", "half"], {}),
        ("oct.png", ["--encoding", "oct"], {"encoding": "oct"}),
    ):
        assert main(["height2normal", str(files["height"]), str(tmp_path / f"cli_{name}"), *flags, *more]) == 0
        call(studio, "/api/export", {"id": document, "path": str(tmp_path / name), **export})
        assert same_file(tmp_path / name, tmp_path / f"cli_{name}"), name


@pytest.mark.parametrize("container", ["dds", "ktx2"])
def test_an_uploaded_texture_is_read_as_convert_reads_it(files, tmp_path, container):
    texture = tmp_path / f"map.{container}"
    assert main(["convert", str(files["normal"]), str(texture), "--format", "bc5", "-q"]) == 0
    reference = tmp_path / "convert.png"
    assert main(["convert", str(texture), str(reference), "-q"]) == 0
    with Studio().start() as session:
        _, data = call(session, f"/api/upload?name=map.{container}", texture.read_bytes())
        document = json.loads(data)
        assert document["kind"] == "normal" and (document["width"], document["height"]) == (45, 37)
        shown = rgba(*call(session, f"/api/texels?id={document['id']}"))[:, :, :3].astype(int)
        assert np.abs(shown - read_image(reference).astype(int)).max() <= 1  # 8-bit codes of its normals
        call(session, "/api/export", {"id": document["id"], "path": str(tmp_path / "studio.png")})
        np.testing.assert_array_equal(read_image(tmp_path / "studio.png"), read_image(reference))


def test_a_height_map_exports_as_convert_writes_one_channel(studio, files, tmp_path):
    reference = tmp_path / "convert.dds"
    assert main(["convert", str(files["height"]), str(reference), "--format", "bc4", "--mips", "-q"]) == 0
    height = ids(studio)["bump.png"]
    call(studio, "/api/export", {"id": height, "path": str(tmp_path / "studio.dds"), "format": "bc4", "mips": True})
    assert (tmp_path / "studio.dds").read_bytes() == reference.read_bytes()
    # integrated heights (mean 0, in texels) lie outside bc4's [0, 1]: refused, nothing written
    headers, _ = call(studio, "/api/normal2height", {"id": ids(studio)["bump_normal.png"]})
    body = {"id": headers["X-Document"], "path": str(tmp_path / "h.dds"), "format": "bc4"}
    status, _, data = request(studio, "POST", "/api/export", body)
    one_line_error(status, data, 400)
    assert not (tmp_path / "h.dds").exists()


def test_a_float_height_with_holes_is_refused_or_replaced_as_the_command_does(files, tmp_path):
    rows, cols = np.mgrid[0:21, 0:17]
    height = (np.sin(cols / 3.0) * np.cos(rows / 4.0)).astype(np.float32)
    height[5, 7], height[0, 0] = np.nan, np.inf
    exr = write_image(tmp_path / "holes.exr", height[:, :, None])
    out = tmp_path / "cli.png"
    assert main(["height2normal", str(exr), str(out), "--replace-nonfinite", "0.25", "--border", "reflect", "-q"]) == 0
    with Studio().start() as session:
        _, data = call(session, "/api/upload?name=holes.exr", exr.read_bytes())
        document = json.loads(data)["id"]
        status, _, data = request(session, "POST", "/api/height2normal", {"id": document})
        assert "finite" in one_line_error(status, data, 400).lower()
        body = {"id": document, "replace_nonfinite": 0.25, "border": "reflect"}
        np.testing.assert_array_equal(rgba(*call(session, "/api/height2normal", body))[:, :, :3], read_image(out))
        grey = rgba(*call(session, f"/api/texels?id={document}"))[:, :, 0]  # floats clipped to [0, 1]
        expected = np.rint(np.clip(np.nan_to_num(height, nan=0.0), 0, 1) * 255).astype(np.uint8)
        np.testing.assert_array_equal(grey, expected)


def test_a_preview_is_the_map_shrunk_to_the_view_and_the_document_stays_whole(studio, files):
    """``?preview=W,H``: the answer is the map reduced by f = ⌊max(width/W, height/H)⌋, each
    texel the rounded mean of an f × f block (within one code of the exact mean: OpenCV's
    fixed-point rounding; the ragged last row of blocks filled out by repeating the last row);
    the document keeps the whole map, which /api/texels sends."""
    height_id = ids(studio)["bump.png"]  # 45 × 37
    whole = height_to_normal_map(read_image(files["height"]), alpha=True, bits=8)
    headers, data = call(studio, "/api/height2normal?preview=20,12", {"id": height_id})
    factor = 3  # max(45 / 20, 37 / 12) = 3.08
    assert (headers["X-Reduced"], headers["X-Full-Width"], headers["X-Full-Height"]) == ("3", "45", "37")
    shown = rgba(headers, data)
    assert shown.shape == (13, 15, 4)  # ⌈37 / 3⌉ × ⌈45 / 3⌉
    padded = np.concatenate([whole, whole[-1:].repeat(2, axis=0)])  # the last row repeated: 39 rows
    blocks = padded.reshape(13, factor, 15, factor, 4).astype(np.float64).mean(axis=(1, 3))
    assert np.abs(shown.astype(np.float64) - blocks).max() <= 1
    texels_headers, texels_data = call(studio, f"/api/texels?id={headers['X-Document']}")
    np.testing.assert_array_equal(rgba(texels_headers, texels_data), whole)
    # a view as large as the map, or larger: the whole map, no reduction
    headers, data = call(studio, "/api/height2normal?preview=45,37", {"id": height_id})
    assert "X-Reduced" not in headers
    np.testing.assert_array_equal(rgba(headers, data), whole)
    for bad in ("0,10", "ten,10", "5"):
        status, _, data = request(studio, "POST", f"/api/height2normal?preview={bad}", {"id": height_id})
        assert "preview" in one_line_error(status, data, 400)


def test_an_export_onto_a_full_disk_writes_nothing_and_says_so(tmp_path):
    """Export onto a 2 MiB tmpfs of a map whose float EXR is larger: one line, no file, no
    temporary left, the studio still answering (the publication transaction, as every command)."""
    if os.geteuid() != 0:
        pytest.skip("mounting a 2 MiB tmpfs for the full-disk test needs root")
    small = tmp_path / "small"
    small.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(small)], capture_output=True, text=True
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        heights = np.random.default_rng(3).random((640, 640)).astype(np.float32)
        height_file = write_image(tmp_path / "noise.exr", heights[:, :, None])
        with Studio([height_file]).start() as running:
            headers, _ = call(running, "/api/height2normal", {"id": ids(running)["noise.exr"]})
            status, _, data = request(
                running,
                "POST",
                "/api/export",
                {"id": headers["X-Document"], "path": str(small / "n.exr"), "bits": "float"},
            )
            message = one_line_error(status, data, status)
            assert status >= 400 and "space" in message.lower(), (status, message)
            assert os.listdir(small) == []
            call(running, "/api/state")  # still serving
    finally:
        subprocess.run(["umount", "-l", str(small)], check=False)


def test_a_one_texel_height_an_empty_upload_and_a_non_utf8_name(tmp_path):
    """A 1×1 height named by a non-UTF-8 file name opens and makes its 1×1 map (the flat normal,
    the library's codes; a preview of a 1×1 view is the map itself); an empty upload is refused
    in one line and nothing is kept."""
    name = tmp_path / os.fsdecode(b"h\xff\xfe.png")
    write_image(name, np.full((1, 1, 1), 128, np.uint8))
    with Studio([name]).start() as running:
        (described,) = json.loads(call(running, "/api/state")[1])["documents"]
        assert (described["width"], described["height"]) == (1, 1)
        headers, data = call(running, "/api/height2normal?preview=1,1", {"id": described["id"]})
        np.testing.assert_array_equal(rgba(headers, data), height_to_normal_map(read_image(name), alpha=True, bits=8))
        assert rgba(headers, data).tolist() == [[[128, 128, 255, 255]]]
        status, _, data = request(running, "POST", "/api/upload?name=empty.png", b"")
        assert "empty.png" in one_line_error(status, data, 400)
        assert os.listdir(running.folder) == []
