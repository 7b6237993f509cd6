"""``normaltools studio``: the toolkit in a browser page served from this machine.

A local HTTP server (``server.Studio``, the standard library's ``ThreadingHTTPServer`` on
127.0.0.1) serves the page in ``static/`` and a small JSON/binary API whose handlers call the
library: height → normal with every ``height2normal`` option, inspection and repair, blending,
normal → height, curvature, scenes for the lit 3D view (meshes with their tangents, cameras and
lights as ``normaltools render`` uses them) and export through the verified publication.

Security (docs/studio.md, "Security"): bound to 127.0.0.1 only; every request carries the
session's unguessable token (in the URL, a header or the session cookie); the Host and Origin
headers must name this server; state-changing requests need the token in a header (which no
other site can send); uploads are size-limited and kept in a private temporary folder removed at
exit; files are read only when the user named them on the command line or uploaded them, and
written only where the user exports.
"""

from . import api, scene_api  # noqa: F401  (their routes fill server.ROUTES; imported here, not by the server)
from .server import Studio

__all__ = ["Studio"]
