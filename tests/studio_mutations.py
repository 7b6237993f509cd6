"""Each security rule (and each API equality) of tests/test_studio_server.py taken out of the
studio's code in turn, to see its test fail: ``python tests/studio_mutations.py [NAME...]``.

Every mutation edits normaltools/studio/*.py or cli/studio.py in place, runs the one test that
guards it, and restores the file (also when interrupted). A line "PASSES" is a rule no test sees.
Not collected by pytest (no ``test_`` prefix); run it after changing the server or its tests.
"""

import pathlib
import subprocess
import sys

root = pathlib.Path(__file__).resolve().parent.parent
S, A = "normaltools/studio/server.py", "normaltools/studio/api.py"
MUTATIONS = [
    (
        "bind 0.0.0.0",
        S,
        "_Server((HOST, int(port)), _Handler)",
        '_Server(("0.0.0.0", int(port)), _Handler)',
        "test_listens_on_127_0_0_1_only",
    ),
    (
        "no token for GET",
        S,
        "if not any(_same(candidate, self.token) for candidate in candidates):",
        "if False:",
        "test_no_token_or_a_wrong_token_is_refused_everywhere",
    ),
    (
        "no query token",
        S,
        'candidates = [query.get("token"), header_token',
        "candidates = [header_token",
        "test_token_in_query_header_or_cookie_is_accepted_for_get",
    ),
    (
        "no cookie token",
        S,
        ", _cookie(headers, self.cookie_name)]",
        "]",
        "test_token_in_query_header_or_cookie_is_accepted_for_get",
    ),
    (
        "cookie for POST",
        S,
        'if method not in ("GET", "HEAD"):',
        "if False:",
        "test_state_changes_need_the_header_token",
    ),
    ("no Host check", S, "if host not in allowed_hosts:", "if False:", "test_a_foreign_host_is_refused"),
    (
        "no Origin check",
        S,
        "if origin is not None and origin not in self.origins:",
        "if False:",
        "test_a_foreign_origin_is_refused",
    ),
    (
        "no fetch-site check",
        S,
        'if headers.get("Sec-Fetch-Site") == "cross-site":',
        "if False:",
        "test_cross_site_fetches_are_refused",
    ),
    (
        "CORS granted",
        S,
        '"Cache-Control": "no-store",',
        '"Cache-Control": "no-store", "Access-Control-Allow-Origin": "*",',
        "test_no_answer_ever_grants_cors",
    ),
    (
        "limit after reading",
        S,
        "if int(length) > studio.max_upload:",
        "if int(length) > studio.max_upload and self.rfile.read(int(length)):",
        "test_an_upload_over_the_limit_is_refused_before_its_body_is_read",
    ),
    (
        "folder kept at close",
        S,
        "shutil.rmtree(self.folder, ignore_errors=True)\n\n    def __enter__",
        "pass\n\n    def __enter__",
        "test_uploads_stay_in_the_private_folder_removed_at_close",
    ),
    (
        "upload name not sanitized",
        S,
        'safe = re.sub(r"[^A-Za-z0-9._-]", "_", Path(str(name)).name)[-100:].lstrip(".") or "file"',
        "safe = str(name)",
        "test_uploads_stay_in_the_private_folder_removed_at_close",
        (
            A,
            'name = Path(request.query.get("name") or "upload").name or "upload"',
            'name = request.query.get("name") or "upload"',
        ),
    ),
    (
        "static by path",
        S,
        "entry = static_files().get(name)",
        'entry = resources.files(__package__) / "static" / name\n        entry = entry if entry.is_file() else None',
        "test_no_route_reads_a_path_the_user_did_not_name_or_upload",
    ),
    (
        "ids as paths",
        S,
        "            document = self.documents.get(str(identifier))",
        '            document = self.documents.get(str(identifier))\n            if document is None and Path(str(identifier)).is_file():\n                from .api import open_file\n                document = open_file(self, Path(str(identifier)), source="named")',
        "test_no_route_reads_a_path_the_user_did_not_name_or_upload",
    ),
    (
        "export over existing",
        A,
        "if target.exists() and not overwrite:",
        "if False:",
        "test_export_writes_only_the_path_asked",
    ),
    (
        "export over inputs",
        A,
        "    inputs = _inputs(studio)\n    if document.pixels",
        "    inputs = []\n    if document.pixels",
        "test_export_never_replaces_an_input",
    ),
    (
        "short token",
        S,
        "secrets.token_urlsafe(32)",
        "secrets.token_urlsafe(8)",
        "test_the_token_has_at_least_128_bits_from_secrets",
    ),
    (
        "upload kept on failure",
        A,
        "        path.unlink(missing_ok=True)\n        message =",
        "        message =",
        "test_an_upload_that_is_no_image_or_mesh_is_refused_and_not_kept",
    ),
    (
        "sigterm not handled",
        "cli/studio.py",
        "saved = signal.signal(signal.SIGTERM, _stop) if main else None",
        "saved = signal.getsignal(signal.SIGTERM) if main else None",
        "test_the_command_closes_cleanly_on_sigterm_and_ctrl_c",
    ),
    (
        "h2n options dropped",
        A,
        "_pixels(source), alpha=True, bits=8, backend=studio.backend, **checked.keywords()",
        "_pixels(source), alpha=True, bits=8, backend=studio.backend",
        "test_height2normal_equals_the_command_bit_for_bit",
    ),
    (
        "dds mip border",
        A,
        'border=options["border"] or "wrap",',
        'border="wrap",',
        "test_a_bc5_dds_with_mips_equals_convert",
    ),
    (
        "fix y ignored",
        A,
        'return repair_normal_map(image, report, y="directx", backend=backend)',
        'return repair_normal_map(image, report, y="opengl", backend=backend)',
        "test_inspect_reports_as_the_command_and_fixes_as_inspect_fix",
    ),
    (
        "n2h grey /256",
        A,
        "codes.astype(np.float64) / 257.0",
        "codes.astype(np.float64) / 256.0",
        "test_blend_normal2height_and_curvature_equal_their_commands",
    ),
    (
        "blend tile dropped",
        A,
        '            tile=tile,\n            y=options["y"],',
        '            y=options["y"],',
        "test_blend_normal2height_and_curvature_equal_their_commands",
    ),
    (
        "download differs",
        A,
        '    options = _export_options({**options, "format": fmt, "overwrite": False})',
        '    options = _export_options({**options, "format": fmt, "overwrite": False, "quality": "fast"})',
        "test_download_sends_the_bytes_export_writes",
    ),
    (
        "h2n texture from codes",
        A,
        '            if operation == "height2normal":  # height2normal H OUT.dds',
        "            if False:  # height2normal H OUT.dds",
        "test_a_height2normal_result_exports_what_the_command_writes",
    ),
]
only = sys.argv[1:]
for name, first_file, first_old, first_new, test, *more in MUTATIONS:
    if only and name not in only:
        continue
    originals = {}
    for file, old, new in [(first_file, first_old, first_new), *more]:
        path = root / file
        original = originals.setdefault(path, path.read_text())
        text = path.read_text()
        assert text.count(old) == 1, (name, text.count(old))
        path.write_text(text.replace(old, new))
    try:
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "pytest",
                "-x",
                "-q",
                "-p",
                "no:cacheprovider",
                f"tests/test_studio_server.py::{test}",
            ],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        for path, original in originals.items():
            path.write_text(original)
    verdict = "FAILS (good)" if result.returncode != 0 else "PASSES (bad: the test does not see it)"
    print(f"{name:28} {test:70} {verdict}", flush=True)
