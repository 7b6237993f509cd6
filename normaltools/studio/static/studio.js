// The studio page: documents, the 2D map, the 3D view and the panels that call the API.
//
// Every request carries the session token (from the URL) in the X-Studio-Token header. An API
// error ({"error": "..."}) ends in the status line, never in an uncaught exception. Height →
// normal is live: one request in flight at a time; moves made meanwhile keep only the latest
// settings, sent when the answer is drawn. Each move's time from its `input` event to the first
// animation frame after its map is drawn goes into window.studioTimings (the bench reads it).

export const token = new URLSearchParams(location.search).get("token");

/** fetch with the token; a refused request throws an Error with the API's one line. */
export async function api(path, options = {}) {
  const headers = { "X-Studio-Token": token, ...(options.headers || {}) };
  const response = await fetch(path, { ...options, headers });
  if (!response.ok) {
    let message = `${response.status} ${response.statusText}`;
    try {
      const { error } = await response.json();
      if (error) message = error;
    } catch {
      // not JSON: the status says it
    }
    throw new Error(message);
  }
  return response;
}

function postJSON(path, body) {
  return api(path, { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
}

const $ = (id) => document.getElementById(id);

// Choice lists the page falls back on where /api/state does not list them.
const FALLBACK = {
  filters: ["sobel3"],
  borders: ["wrap", "clamp", "mirror", "reflect"],
  y_conventions: ["opengl", "directx"],
  channels: ["luminance", "average", "max", "r", "g", "b", "a"],
  blend_methods: ["rnm", "udn", "whiteout", "partial-derivative", "linear"],
  texture_formats: ["bc5", "bc5s", "bc3n", "bc1", "bc7", "eac-rg11", "astc4x4", "rgba8", "rg8", "rg16", "rgba16f"],
  scenes: ["plane", "sphere", "torus", "wall"],
  tangents: ["mikktspace", "lengyel", "analytic"],
};

const state = {
  documents: [],
  choices: { ...FALLBACK },
  current: null, // the selected document
  shown: null, // the id of the map in the 2D view
  viewer: null,
  sceneLoaded: false,
  shownVersion: 0, // counts the maps drawn in the 2D view (a result keeps its id as it changes)
  viewerVersion: -1, // the 2D view's map the 3D view shows
};

// --- the status line ------------------------------------------------------------------------

function say(message, kind = "info") {
  const status = $("status");
  status.textContent = message;
  status.dataset.kind = kind;
}

/** Run an action; an error goes to the status line (and is not rethrown). */
async function attempt(action) {
  try {
    return await action();
  } catch (error) {
    say(error && error.message ? error.message : String(error), "error");
    return undefined;
  }
}

// --- documents ------------------------------------------------------------------------------

function fillSelect(select, values, preferred = null) {
  const previous = select.value || preferred;
  select.replaceChildren(
    ...values.map((value) => {
      const option = document.createElement("option");
      if (typeof value === "object") {
        option.value = value.value;
        option.textContent = value.label;
      } else {
        option.value = option.textContent = value;
      }
      return option;
    }),
  );
  if ([...select.options].some((option) => option.value === previous)) select.value = previous;
}

function listOf(value, fallback) {
  if (Array.isArray(value)) return value;
  if (value && typeof value === "object") return Object.keys(value);
  return fallback;
}

async function refreshState() {
  const answer = await (await api("/api/state")).json();
  state.documents = answer.documents || [];
  for (const key of Object.keys(FALLBACK)) state.choices[key] = listOf(answer[key], FALLBACK[key]);
  // the library's defaults first (height2normal's, blend's, convert's)
  fillSelect($("filter"), state.choices.filters, "sobel3");
  fillSelect($("border"), state.choices.borders, "wrap");
  fillSelect($("y"), state.choices.y_conventions, "opengl");
  fillSelect($("channel"), state.choices.channels, "luminance");
  fillSelect($("blend-method"), state.choices.blend_methods, "rnm");
  fillSelect($("export-block"), state.choices.texture_formats, "bc5");
  const normals = state.documents.filter((d) => d.kind === "normal");
  fillSelect($("blend-detail"), normals.map((d) => ({ value: d.id, label: d.name })));
  const meshes = state.documents.filter((d) => d.kind === "mesh");
  fillSelect($("scene"), [...state.choices.scenes, ...meshes.map((d) => ({ value: d.id, label: d.name }))], "plane");
  fillSelect($("tangents"), state.choices.tangents, "mikktspace");
  renderDocuments();
}

function renderDocuments() {
  const list = $("documents");
  list.replaceChildren(
    ...state.documents.map((d) => {
      const item = document.createElement("li");
      const button = document.createElement("button");
      button.type = "button";
      button.dataset.id = d.id;
      button.className = d.id === (state.current && state.current.id) ? "selected" : "";
      const size = d.width ? ` ${d.width}×${d.height}` : d.triangles ? ` ${d.triangles} triangles` : "";
      button.textContent = `${d.name}`;
      const meta = document.createElement("small");
      meta.textContent = ` ${d.kind}${size}`;
      button.append(meta);
      button.addEventListener("click", () => attempt(() => select(d.id)));
      item.append(button);
      return item;
    }),
  );
}

async function select(id) {
  const chosen = state.documents.find((d) => d.id === id);
  if (!chosen) throw new Error(`no document ${id}`);
  state.current = chosen;
  renderDocuments();
  $("height-panel").classList.toggle("inactive", chosen.kind !== "height");
  $("normal-panel").classList.toggle("inactive", chosen.kind === "mesh");
  if (chosen.kind === "height") {
    moved(); // the map of the current settings
  } else if (chosen.kind === "normal") {
    const response = await api(`/api/texels?id=${encodeURIComponent(id)}`);
    await drawTexels(response);
    say(`${chosen.name}: ${chosen.width}×${chosen.height} normal map`);
  } else if (chosen.kind === "mesh") {
    $("scene").value = chosen.id;
    await loadScene();
    say(`${chosen.name}: ${chosen.triangles} triangles`);
  }
}

async function upload(files) {
  let last = null;
  for (const file of files) {
    say(`uploading ${file.name}…`);
    const response = await api(`/api/upload?name=${encodeURIComponent(file.name)}`, { method: "POST", body: file });
    last = await response.json();
  }
  await refreshState();
  if (last) await select(last.id);
}

// --- the 2D view ----------------------------------------------------------------------------

/** Draw an RGBA8 texels answer (X-Width, X-Height, X-Document); returns its timings in ms. */
async function drawTexels(response, times = {}, { wholeOfShown = false } = {}) {
  const width = Number(response.headers.get("X-Width"));
  const height = Number(response.headers.get("X-Height"));
  const id = response.headers.get("X-Document");
  const bytes = new Uint8ClampedArray(await response.arrayBuffer());
  times.received = performance.now();
  if (!(width > 0 && height > 0) || bytes.length !== width * height * 4) {
    throw new Error(`the server sent ${bytes.length} bytes for ${width}×${height} RGBA8 texels`);
  }
  const canvas = $("map2d");
  if (canvas.width !== width || canvas.height !== height) {
    canvas.width = width;
    canvas.height = height;
  }
  canvas.getContext("2d").putImageData(new ImageData(bytes, width, height), 0, 0);
  times.drawn = performance.now();
  const known = state.documents.find((d) => d.id === id);
  if (!known && id) await refreshState();
  state.shown = id;
  if (!wholeOfShown) state.shownVersion += 1; // the whole map of a reduced one is the same map
  canvas.dataset.version = String(state.shownVersion);
  const shownDocument = state.documents.find((d) => d.id === id);
  $("map-caption").textContent = shownDocument ? `${shownDocument.name} (${width}×${height})` : `${width}×${height}`;
  canvas.dataset.document = id || "";
  // a reduced map (while a slider moves) until the whole one replaces it (fetchWholeMap)
  const reduced = Number(response.headers.get("X-Reduced") || "1");
  canvas.dataset.reduced = String(reduced);
  if (reduced > 1) {
    const full = `${response.headers.get("X-Full-Width")}×${response.headers.get("X-Full-Height")}`;
    $("map-caption").textContent = `${shownDocument ? shownDocument.name : ""} (${full}, shown at 1/${reduced} while moving)`;
  }
  return { width, height, id, bytes, reduced };
}

const nextFrame = () => new Promise((resolve) => requestAnimationFrame(resolve));

// --- height → normal, live ------------------------------------------------------------------

window.studioTimings = [];
let inFlight = false;
let waiting = []; // input-event times of moves not yet on screen

/** The 2D view's size in device pixels: the server shrinks a larger map to it while a slider
 * moves (a whole factor, keeping a texel per displayed pixel); the whole map follows at rest. */
function previewSize() {
  const frame = $("map2d").parentElement.getBoundingClientRect();
  const scale = window.devicePixelRatio || 1;
  return `${Math.max(1, Math.ceil(frame.width * scale))},${Math.max(1, Math.ceil(frame.height * scale))}`;
}

/** How long the controls rest before the whole map replaces a reduced one (ms). */
const WHOLE_MAP_REST_MS = 150;
let wholeMapTimer = null;
let wholeMapFetch = null; // its AbortController while it runs
let lastMoveAt = 0;
/** Each whole map drawn over a reduced one: ms from the last move's event to its frame (the bench). */
window.studioWholeMaps = [];

function cancelWholeMap() {
  clearTimeout(wholeMapTimer);
  if (wholeMapFetch) wholeMapFetch.abort();
  wholeMapFetch = null;
}

function fetchWholeMap(id) {
  cancelWholeMap();
  wholeMapTimer = setTimeout(async () => {
    const controller = new AbortController();
    wholeMapFetch = controller;
    try {
      const response = await api(`/api/texels?id=${encodeURIComponent(id)}`, { signal: controller.signal });
      if (controller.signal.aborted) return;
      await drawTexels(response, {}, { wholeOfShown: true });
      await nextFrame();
      window.studioWholeMaps.push({ after_move_ms: performance.now() - lastMoveAt, id });
    } catch (error) {
      if (error.name !== "AbortError") say(error.message, "error");
    } finally {
      if (wholeMapFetch === controller) wholeMapFetch = null;
    }
  }, WHOLE_MAP_REST_MS);
}

function heightSettings() {
  return {
    id: state.current.id,
    strength: Number($("strength").value),
    filter: $("filter").value,
    border: $("border").value,
    y: $("y").value,
    channel: $("channel").value,
    invert_height: $("invert_height").checked,
  };
}

/** A setting changed (at `when`, the event's time): send it now, or after the request in flight. */
function moved(when = performance.now()) {
  if (!state.current || state.current.kind !== "height") return;
  cancelWholeMap();
  lastMoveAt = when;
  waiting.push(when);
  if (!inFlight) sendHeight();
}

async function sendHeight() {
  inFlight = true;
  const moves = waiting;
  waiting = [];
  const times = { sent: performance.now() };
  const settings = heightSettings();
  try {
    const response = await postJSON(`/api/height2normal?preview=${previewSize()}`, settings);
    times.answered = performance.now();
    const compute = Number(response.headers.get("X-Compute-Ms"));
    const map = await drawTexels(response, times);
    await nextFrame();
    const frame = performance.now();
    for (const start of moves) {
      window.studioTimings.push({
        total_ms: frame - start,
        queued_ms: times.sent - start,
        server_ms: times.answered - times.sent,
        compute_ms: compute,
        transfer_ms: times.received - times.answered,
        draw_ms: times.drawn - times.received,
        frame_ms: frame - times.drawn,
        width: map.width,
        height: map.height,
        reduced: map.reduced,
      });
    }
    if (map.reduced > 1 && !waiting.length) fetchWholeMap(map.id);
    say(`${state.current.name} → normal: strength ${settings.strength}, ${settings.filter}, ${compute.toFixed(0)} ms`);
  } catch (error) {
    say(error.message, "error");
  } finally {
    inFlight = false;
    if (waiting.length) sendHeight();
    else giveToViewer();
  }
}

for (const id of ["filter", "border", "y", "channel", "invert_height"]) {
  $(id).addEventListener("change", (event) => moved(event.timeStamp));
}
$("strength").addEventListener("input", (event) => {
  $("strength-value").textContent = $("strength").value;
  moved(event.timeStamp);
});

// --- the 3D view ----------------------------------------------------------------------------
//
// viewer.js (the 3D view's engineer's): `new Viewer(canvas)`, `load({scene, tangents,
// normalMapId})` fetches a scene (POST /api/scene) and the map's decoded mip chain (GET
// /api/normalmap) and draws; `setNormalMap(pack)` replaces the map. The 3D view follows the 2D
// one when the sliders rest: its pack is several times the texels' size, and fetching it on every
// move would slow the 2D view, which is what a move waits for (VIEWER_REST_MS).

async function startViewer() {
  let module;
  try {
    module = await import("/static/viewer.js");
  } catch {
    $("viewer-note").textContent = "(the 3D view is not available)";
    return;
  }
  try {
    const canvas = $("view3d");
    const frame = canvas.parentElement.getBoundingClientRect();
    canvas.width = Math.max(64, Math.floor(frame.width));
    canvas.height = Math.max(64, Math.floor(frame.height));
    state.viewer = new module.Viewer(canvas);
    window.studioViewer = state.viewer;
  } catch (error) {
    state.viewer = null;
    $("viewer-note").textContent = `(the 3D view failed: ${error.message})`;
  }
}

function sceneSettings() {
  const shown = state.documents.find((d) => d.id === state.shown);
  const normalMapId = shown && shown.kind === "normal" ? shown.id : null;
  return { scene: $("scene").value, tangents: $("tangents").value, normalMapId };
}

async function loadScene() {
  if (!state.viewer) return;
  const version = state.shownVersion;
  await state.viewer.load(sceneSettings());
  state.sceneLoaded = true;
  state.viewerVersion = version;
  $("view3d").dataset.version = String(version);
  applyViewOptions();
}

function applyViewOptions() {
  const viewer = state.viewer;
  if (!viewer) return;
  if (typeof viewer.setConvention === "function") viewer.setConvention($("view-convention").value);
  const tile = Math.max(1, Number($("view-tile").value) || 1);
  if (typeof viewer.setTiling === "function") viewer.setTiling(tile, tile);
}

let viewerBusy = false;
let viewerTimer = null;
/** How long the controls must rest before the 3D view fetches the new map (ms). */
const VIEWER_REST_MS = 250;

/** Bring the 3D view up to the 2D view's map once the controls have rested (coalesced). */
function giveToViewer() {
  if (!state.viewer) return;
  clearTimeout(viewerTimer);
  viewerTimer = setTimeout(updateViewer, VIEWER_REST_MS);
}

function updateViewer() {
  if (viewerBusy || inFlight || waiting.length) return; // the next answer calls giveToViewer again
  const wanted = sceneSettings().normalMapId;
  const version = state.shownVersion;
  if (state.sceneLoaded && version === state.viewerVersion) return;
  viewerBusy = true;
  attempt(async () => {
    try {
      if (!state.sceneLoaded || wanted === null || typeof state.viewer.setNormalMap !== "function") {
        await loadScene();
      } else {
        const pack = await (await api(`/api/normalmap?id=${encodeURIComponent(wanted)}`)).arrayBuffer();
        state.viewer.setNormalMap(pack);
        state.viewer.draw();
        state.viewerVersion = version;
        $("view3d").dataset.version = String(version);
      }
    } finally {
      viewerBusy = false;
    }
    giveToViewer(); // a newer map may have come meanwhile
  });
}

$("scene").addEventListener("change", () => attempt(loadScene));
$("tangents").addEventListener("change", () => attempt(loadScene));
$("view-convention").addEventListener("change", applyViewOptions);
$("view-tile").addEventListener("change", applyViewOptions);

// --- the normal map's tools -----------------------------------------------------------------

/** The normal map the tools work on: the one shown, else the selected normal document. */
function normalId() {
  const shown = state.documents.find((d) => d.id === state.shown);
  if (shown && shown.kind === "normal") return shown.id;
  if (state.current && state.current.kind === "normal") return state.current.id;
  throw new Error("open a normal map, or make one from a height map, first");
}

/** inspect's answer: {report: {encoding, convention, srgb, tiling, statistics: {verdict,
 *  confidence, figures}}, summary: its text, fixes: [{fix, label}]} (a bare report reads too). */
function showReport(answer) {
  const report = answer.report || answer;
  const list = document.createElement("dl");
  for (const key of ["convention", "srgb", "encoding", "tiling"]) {
    const finding = report[key];
    if (finding === undefined) continue;
    const term = document.createElement("dt");
    term.textContent = key === "srgb" ? "sRGB damage" : key;
    const detail = document.createElement("dd");
    detail.className = `finding-${key}`;
    detail.textContent =
      finding && typeof finding === "object" && "verdict" in finding
        ? `${finding.verdict} (confidence ${Number(finding.confidence).toFixed(2)})`
        : describe(finding);
    list.append(term, detail);
  }
  const parts = [list];
  if (answer.summary) {
    const text = document.createElement("pre");
    text.className = "summary";
    // the summary's indented lines: the figures behind the verdicts listed above
    text.textContent = answer.summary
      .split("\n")
      .filter((line) => /^\s/.test(line))
      .map((line) => line.trim())
      .join("\n");
    parts.push(text);
  }
  $("report").replaceChildren(...parts);
  const fixes = Array.isArray(answer.fixes) ? answer.fixes : Array.isArray(report.fixes) ? report.fixes : [];
  $("fixes").replaceChildren(
    ...fixes.map((fix) => {
      const name = typeof fix === "string" ? fix : fix.fix || fix.name;
      const button = document.createElement("button");
      button.type = "button";
      button.className = "fix";
      button.dataset.fix = name;
      button.textContent = name;
      if (typeof fix === "object" && fix.label) button.title = fix.label;
      button.addEventListener("click", () => attempt(() => applyFix(name)));
      return button;
    }),
  );
}

function describe(value) {
  if (value === null || typeof value !== "object") return String(value);
  if (Array.isArray(value)) return value.map(describe).join(", ");
  return Object.entries(value)
    .map(([k, v]) => `${k}: ${typeof v === "number" ? +v.toFixed(4) : describe(v)}`)
    .join("; ");
}

async function inspect() {
  const id = normalId();
  say("inspecting…");
  const answer = await (await postJSON("/api/inspect", { id })).json();
  showReport(answer);
  say(`inspected ${state.documents.find((d) => d.id === id)?.name ?? id}`);
}

async function applyFix(fix) {
  const response = await postJSON("/api/fix", { id: normalId(), fix });
  await drawAnswer(response, `fixed: ${fix}`);
  await inspect();
}

/** A texels answer is drawn; a JSON one (a document) is selected. */
async function drawAnswer(response, message) {
  const type = response.headers.get("Content-Type") || "";
  if (type.startsWith("application/octet-stream")) {
    await drawTexels(response);
    giveToViewer();
  } else {
    const answer = await response.json();
    await refreshState();
    if (answer.id) await select(answer.id);
  }
  say(message);
}

$("inspect").addEventListener("click", () => attempt(inspect));
$("blend").addEventListener("click", () =>
  attempt(async () => {
    const body = {
      base: normalId(),
      detail: $("blend-detail").value,
      method: $("blend-method").value,
      strength: Number($("blend-strength").value),
      tile: Number($("blend-tile").value),
    };
    if (!body.detail) throw new Error("open a second normal map to blend in as the detail");
    await drawAnswer(await postJSON("/api/blend", body), `blended (${body.method})`);
  }),
);
$("normal2height").addEventListener("click", () =>
  attempt(async () => drawAnswer(await postJSON("/api/normal2height", { id: normalId() }), "normal → height")),
);
$("curvature").addEventListener("click", () =>
  attempt(async () => drawAnswer(await postJSON("/api/curvature", { id: normalId() }), "curvature")),
);

// --- export ---------------------------------------------------------------------------------

const TEXTURE_CONTAINERS = ["dds", "ktx2"];

/** The shown map's id (any kind: a height or curvature map exports too). */
function exportId() {
  const id = state.shown || (state.current && state.current.id);
  if (!id) throw new Error("nothing to export yet: open a file");
  return id;
}

function exportSettings() {
  const format = $("export-format").value;
  const texture = TEXTURE_CONTAINERS.includes(format);
  return {
    format,
    block: texture ? $("export-block").value : null,
    bits: texture ? null : $("export-bits").value,
    mips: texture && $("export-mips").checked,
  };
}

/** The path field's extension follows the format menu. */
function matchExtension() {
  const field = $("export-path");
  const format = $("export-format").value;
  const texture = TEXTURE_CONTAINERS.includes(format);
  $("export-block").disabled = !texture;
  $("export-mips").disabled = !texture;
  $("export-bits").disabled = texture;
  if (field.value) field.value = field.value.replace(/(\.[A-Za-z0-9]+)?$/, `.${format}`);
}

$("export-format").addEventListener("change", matchExtension);
$("export").addEventListener("click", () =>
  attempt(async () => {
    const path = $("export-path").value.trim();
    if (!path) throw new Error("type the path to export to");
    const settings = exportSettings();
    const body = { id: exportId(), path, format: settings.block, bits: settings.bits, mips: settings.mips };
    body.overwrite = $("export-overwrite").checked;
    for (const key of Object.keys(body)) if (body[key] === null) delete body[key];
    const answer = await (await postJSON("/api/export", body)).json();
    say(`exported ${answer.path || path}${answer.summary ? ` (${answer.summary})` : ""}`);
  }),
);
$("download").addEventListener("click", () =>
  attempt(async () => {
    const settings = exportSettings();
    const query = new URLSearchParams({ id: exportId(), format: settings.format });
    if (settings.block) query.set("block", settings.block);
    if (settings.bits) query.set("bits", settings.bits);
    if (settings.mips) query.set("mips", "1");
    const response = await api(`/api/download?${query}`);
    const blob = await response.blob();
    const disposition = response.headers.get("Content-Disposition") || "";
    const named = /filename="?([^";]+)"?/.exec(disposition);
    const shown = state.documents.find((d) => d.id === exportId());
    const stem = shown ? shown.name.replace(/\.[^.]*$/, "") : "map";
    const link = $("download-link");
    link.href = URL.createObjectURL(blob);
    link.download = named ? named[1] : `${stem}.${settings.format}`;
    link.click();
    setTimeout(() => URL.revokeObjectURL(link.href), 60_000);
    say(`downloaded ${link.download} (${blob.size.toLocaleString()} bytes)`);
  }),
);

// --- opening files --------------------------------------------------------------------------

$("open-file").addEventListener("change", (event) =>
  attempt(async () => {
    await upload([...event.target.files]);
    event.target.value = "";
  }),
);

let dragDepth = 0;
window.addEventListener("dragenter", (event) => {
  event.preventDefault();
  dragDepth += 1;
  $("drop-overlay").hidden = false;
});
window.addEventListener("dragleave", () => {
  dragDepth = Math.max(0, dragDepth - 1);
  if (!dragDepth) $("drop-overlay").hidden = true;
});
window.addEventListener("dragover", (event) => event.preventDefault());
window.addEventListener("drop", (event) => {
  event.preventDefault();
  dragDepth = 0;
  $("drop-overlay").hidden = true;
  const files = [...(event.dataTransfer ? event.dataTransfer.files : [])];
  if (files.length) attempt(() => upload(files));
});

// --- start ----------------------------------------------------------------------------------

window.addEventListener("unhandledrejection", (event) => {
  event.preventDefault();
  say(event.reason && event.reason.message ? event.reason.message : String(event.reason), "error");
});

async function start() {
  await startViewer();
  await refreshState();
  matchExtension();
  const first = state.documents.find((d) => d.kind === "height") || state.documents[0];
  if (first) await select(first.id);
  else say("open or drop a height map, a normal map or a mesh");
}

attempt(start).finally(() => {
  document.body.dataset.ready = "true";
});
