// pvswarm live view: the plant in true geometry (a local metric projection, SVG), the drones,
// their routes, coverage and the timeline, kept current by the server's event stream
// (/api/stream: a snapshot, then updates). Works offline; tiles only when configured.
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const EARTH_R = 6371000;
const STALE_MS = 5000;          // no message for this long: the stream is dead, reconnect
const RETRY_MS = [1000, 2000, 5000];
const MAX_EVENTS_SHOWN = 200;
const FIT_MARGIN = 0.1;
const TILE_PX = 256;
const MAX_TILES = 64;
const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf",
                 "#8c564b", "#e377c2", "#bcbd22", "#393b79", "#637939", "#843c39"];

const S = {
  mission: null, origin: null, fleet: "",
  waypoints: new Map(), passes: new Map(), tables: [], rejections: new Map(),
  footprints: new Map(), gaps: [], drones: new Map(), routes: new Map(), tracks: new Map(),
  events: [], generatedAt: 0,
  progress: null, coverage: null, ended: false, lostAt: new Map(), selected: null,
  tiles: null,
};
const V = { x: -100, y: -100, w: 200, h: 200, fitted: false };
const el = (id) => document.getElementById(id);
const svg = el("map");

// -- projection: metres east / south of the origin (SVG y points down) -------------------
function project(lon, lat) {
  const o = S.origin;
  const x = (lon - o.lon) * Math.PI / 180 * EARTH_R * Math.cos(o.lat * Math.PI / 180);
  const y = -(lat - o.lat) * Math.PI / 180 * EARTH_R;
  return [x, y];
}
function unproject(x, y) {
  const o = S.origin;
  const lat = o.lat - y / EARTH_R * 180 / Math.PI;
  const lon = o.lon + x / (EARTH_R * Math.cos(o.lat * Math.PI / 180)) * 180 / Math.PI;
  return [lon, lat];
}
function chooseOrigin(doc) {
  const pts = [];
  for (const w of doc.plant.waypoints) pts.push([w.lon, w.lat]);
  for (const t of doc.plant.tables) pts.push(...t.ring);
  for (const d of doc.drones) if (d.lat !== null) pts.push([d.lon, d.lat]);
  if (!pts.length) return null;
  const lons = pts.map((p) => p[0]), lats = pts.map((p) => p[1]);
  return { lon: (Math.min(...lons) + Math.max(...lons)) / 2,
           lat: (Math.min(...lats) + Math.max(...lats)) / 2 };
}

// -- view box, zoom and pan -------------------------------------------------------------
function metresPerPixel() {
  const r = svg.getBoundingClientRect();
  return r.width ? V.w / r.width : 1;
}
function applyView() {
  const r = svg.getBoundingClientRect();
  if (r.width && r.height) {  // keep the aspect of the element: true geometry
    const aspect = r.height / r.width;
    const cy = V.y + V.h / 2;
    V.h = V.w * aspect; V.y = cy - V.h / 2;
  }
  svg.setAttribute("viewBox", `${V.x} ${V.y} ${V.w} ${V.h}`);
  const k = metresPerPixel();
  for (const g of svg.querySelectorAll("[data-px]")) {
    g.setAttribute("transform", `translate(${g.dataset.x} ${g.dataset.y}) scale(${k})`);
  }
  drawScale(k);
  scheduleTiles();
}
function fit() {
  const pts = [];
  for (const w of S.waypoints.values()) pts.push(project(w.lon, w.lat));
  for (const t of S.tables) for (const p of t.ring) pts.push(project(p[0], p[1]));
  for (const d of S.drones.values()) if (d.lat !== null) pts.push(project(d.lon, d.lat));
  for (const track of S.tracks.values()) for (const p of track) pts.push(project(p[0], p[1]));
  if (!pts.length) return;
  const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
  let x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  const r = svg.getBoundingClientRect();
  const aspect = r.width ? r.height / r.width : 1;
  let w = Math.max(x1 - x0, 20), h = Math.max(y1 - y0, 20);
  w *= 1 + 2 * FIT_MARGIN; h *= 1 + 2 * FIT_MARGIN;
  if (h / w > aspect) w = h / aspect;
  V.w = w; V.h = w * aspect;
  V.x = (x0 + x1) / 2 - V.w / 2; V.y = (y0 + y1) / 2 - V.h / 2;
  V.fitted = true;
  applyView();
}
function screenToMap(cx, cy) {
  const r = svg.getBoundingClientRect();
  return [V.x + (cx - r.left) / r.width * V.w, V.y + (cy - r.top) / r.height * V.h];
}
function zoomAt(cx, cy, factor) {
  const [mx, my] = screenToMap(cx, cy);
  V.x = mx - (mx - V.x) * factor; V.y = my - (my - V.y) * factor;
  V.w *= factor; V.h *= factor;
  applyView();
}
const pointers = new Map();
let pinch = null;
svg.addEventListener("wheel", (e) => {
  e.preventDefault();
  zoomAt(e.clientX, e.clientY, Math.exp(e.deltaY * 0.0015));
}, { passive: false });
svg.addEventListener("pointerdown", (e) => {
  pointers.set(e.pointerId, [e.clientX, e.clientY]);
  svg.setPointerCapture(e.pointerId);
  svg.classList.add("dragging");
});
svg.addEventListener("pointermove", (e) => {
  if (!pointers.has(e.pointerId)) return;
  const [px, py] = pointers.get(e.pointerId);
  pointers.set(e.pointerId, [e.clientX, e.clientY]);
  if (pointers.size === 2) {
    const [a, b] = [...pointers.values()];
    const dist = Math.hypot(a[0] - b[0], a[1] - b[1]);
    if (pinch) zoomAt((a[0] + b[0]) / 2, (a[1] + b[1]) / 2, pinch / dist);
    pinch = dist;
    return;
  }
  const k = metresPerPixel();
  V.x -= (e.clientX - px) * k; V.y -= (e.clientY - py) * k;
  applyView();
});
function pointerUp(e) {
  pointers.delete(e.pointerId);
  if (pointers.size < 2) pinch = null;
  if (!pointers.size) svg.classList.remove("dragging");
}
svg.addEventListener("pointerup", pointerUp);
svg.addEventListener("pointercancel", pointerUp);
new ResizeObserver(() => applyView()).observe(svg);
el("fit").addEventListener("click", fit);

function drawScale(k) {
  const target = 120 * k;  // about 120 px
  const steps = [1, 2, 5];
  let metres = 1;
  for (let p = 0; p < 6; p++) for (const s of steps) {
    const m = s * 10 ** p;
    if (m <= target) metres = m;
  }
  el("scale").querySelector(".bar").style.width = `${metres / k}px`;
  el("scale").querySelector(".label").textContent = metres >= 1000 ? `${metres / 1000} km` : `${metres} m`;
}

// -- optional map tiles (only when the server was given a tile URL) ---------------------
let tileTimer = null;
function scheduleTiles() {
  if (!S.tiles || !S.origin) return;
  clearTimeout(tileTimer);
  tileTimer = setTimeout(drawTiles, 150);
}
function tileXY(lon, lat, z) {
  const n = 2 ** z, r = lat * Math.PI / 180;
  return [(lon + 180) / 360 * n, (1 - Math.log(Math.tan(r) + 1 / Math.cos(r)) / Math.PI) / 2 * n];
}
function tileLonLat(x, y, z) {
  const n = 2 ** z;
  const lat = Math.atan(Math.sinh(Math.PI * (1 - 2 * y / n))) * 180 / Math.PI;
  return [x / n * 360 - 180, lat];
}
function drawTiles() {
  const layer = el("layer-tiles");
  layer.replaceChildren();
  const k = metresPerPixel();
  const z = Math.max(0, Math.min(19, Math.round(
    Math.log2(2 * Math.PI * EARTH_R * Math.cos(S.origin.lat * Math.PI / 180) / (TILE_PX * k)))));
  const [lonA, latA] = unproject(V.x, V.y), [lonB, latB] = unproject(V.x + V.w, V.y + V.h);
  const [xa, ya] = tileXY(lonA, latA, z), [xb, yb] = tileXY(lonB, latB, z);
  const tiles = [];
  for (let x = Math.floor(xa); x <= Math.floor(xb); x++)
    for (let y = Math.floor(ya); y <= Math.floor(yb); y++) tiles.push([x, y]);
  if (tiles.length > MAX_TILES) return;
  for (const [x, y] of tiles) {
    const [lon0, lat0] = tileLonLat(x, y, z), [lon1, lat1] = tileLonLat(x + 1, y + 1, z);
    const [px0, py0] = project(lon0, lat0), [px1, py1] = project(lon1, lat1);
    const img = document.createElementNS(SVG, "image");
    img.setAttribute("href", S.tiles.replace("{z}", z).replace("{x}", x).replace("{y}", y)
      .replace("{s}", "abc"[(x + y) % 3]));
    img.setAttribute("x", px0); img.setAttribute("y", py0);
    img.setAttribute("width", px1 - px0); img.setAttribute("height", py1 - py0);
    img.setAttribute("preserveAspectRatio", "none");
    layer.appendChild(img);
  }
}

// -- drawing ----------------------------------------------------------------------------
function node(tag, attrs, parent) {
  const n = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs || {})) n.setAttribute(k, v);
  if (parent) parent.appendChild(n);
  return n;
}
function pathOf(points, closed) {
  if (!points.length) return "";
  const parts = points.map((p, i) => {
    const [x, y] = project(p[0], p[1]);
    return `${i ? "L" : "M"}${x.toFixed(2)} ${y.toFixed(2)}`;
  });
  return parts.join("") + (closed ? "Z" : "");
}
function symbol(parent, lon, lat, cls) {
  const [x, y] = project(lon, lat);
  const g = node("g", { class: cls }, parent);
  g.dataset.px = "1"; g.dataset.x = x.toFixed(2); g.dataset.y = y.toFixed(2);
  g.setAttribute("transform", `translate(${x} ${y}) scale(${metresPerPixel()})`);
  return g;
}
function moveSymbol(g, lon, lat) {
  const [x, y] = project(lon, lat);
  g.dataset.x = x.toFixed(2); g.dataset.y = y.toFixed(2);
  g.setAttribute("transform", `translate(${x} ${y}) scale(${metresPerPixel()})`);
}
function droneColour(id) {
  const ids = [...S.drones.keys()];
  const i = ids.indexOf(id);
  return PALETTE[(i < 0 ? ids.length : i) % PALETTE.length];
}

function drawStatic() {
  for (const id of ["layer-tables", "layer-footprints", "layer-gaps", "layer-passes",
                    "layer-waypoints", "layer-rejections", "layer-drones", "layer-tracks",
                    "layer-planned"]) el(id).replaceChildren();
  for (const t of S.tables) {
    const p = node("path", { class: "table", d: pathOf(t.ring, true) }, el("layer-tables"));
    p.dataset.tableId = t.id;
  }
  for (const f of S.footprints.values()) drawFootprint(f);
  drawGaps();
  for (const p of S.passes.values()) drawPass(p);
  for (const w of S.waypoints.values()) drawWaypoint(w);
  for (const r of S.rejections.values()) drawRejection(r);
}
function drawFootprint(f) {
  let p = el("layer-footprints").querySelector(`[data-capture="${CSS.escape(f.capture_id)}"]`);
  if (!p) { p = node("path", {}, el("layer-footprints")); p.dataset.capture = f.capture_id; }
  p.setAttribute("class", "footprint" + (f.accepted ? "" : " rejected"));
  p.setAttribute("d", pathOf(f.ring, true));
}
function drawGaps() {
  const layer = el("layer-gaps");
  layer.replaceChildren();
  for (const g of S.gaps) {
    const p = node("path", { class: "gap", d: pathOf(g.line, false) }, layer);
    const t = node("title", {}, p); t.textContent = `gap: ${g.id} (pass ${g.pass_id})`;
  }
}
function drawPass(pass) {
  let p = el("layer-passes").querySelector(`[data-pass-id="${CSS.escape(pass.id)}"]`);
  if (!p) { p = node("path", {}, el("layer-passes")); p.dataset.passId = pass.id; }
  p.setAttribute("class", `pass ${pass.state}`);
  p.setAttribute("d", pathOf(pass.line, false));
  if (pass.state === "assigned" && pass.drone_id) p.setAttribute("stroke", droneColour(pass.drone_id));
  else p.removeAttribute("stroke");
}
const wpNodes = new Map();
function drawWaypoint(w) {
  let g = wpNodes.get(w.id);
  if (!g) {
    g = symbol(el("layer-waypoints"), w.lon, w.lat, "wp");
    g.dataset.waypointId = w.id;
    node("circle", { r: 4.5 }, g);
    node("title", {}, g);
    wpNodes.set(w.id, g);
  }
  g.setAttribute("class", `wp ${w.state}`);
  g.dataset.state = w.state;
  const c = g.querySelector("circle");
  if (w.state === "assigned" && w.drone_id) c.setAttribute("stroke", droneColour(w.drone_id));
  else c.removeAttribute("stroke");
  g.querySelector("title").textContent =
    `${w.id}: ${w.state}${w.drone_id ? ` (${w.drone_id})` : ""}` +
    (w.rejections ? ` — ${w.rejections} rejected: ${w.reasons.join("; ")}` : "");
}
const rejNodes = new Map();
function drawRejection(r) {
  let g = rejNodes.get(r.capture_id);
  if (!g) {
    g = symbol(el("layer-rejections"), r.lon, r.lat, "rejection");
    g.dataset.captureId = r.capture_id;
    node("rect", { x: -5, y: -5, width: 10, height: 10, transform: "translate(9 -9) rotate(45)" }, g);
    g.addEventListener("click", (e) => { e.stopPropagation(); select({ rejection: r.capture_id }); });
    rejNodes.set(r.capture_id, g);
  }
  moveSymbol(g, r.lon, r.lat);
  g.dataset.reasons = r.reasons.join("; ");
}
const droneNodes = new Map();
function drawDrone(d) {
  let g = droneNodes.get(d.id);
  if (d.lat === null) { if (g) { g.remove(); droneNodes.delete(d.id); } return; }
  if (!g) {
    g = symbol(el("layer-drones"), d.lon, d.lat, "drone");
    g.dataset.droneId = d.id;
    node("circle", { class: "halo", r: 16 }, g);
    node("path", { class: "body", d: "M0 -12 L8 8 L0 4 L-8 8 Z" }, g);
    node("path", { class: "cross", d: "M-8 -8 L8 8 M8 -8 L-8 8" }, g);
    const label = node("text", { x: 11, y: -9 }, g);
    label.textContent = d.id;
    g.addEventListener("click", (e) => { e.stopPropagation(); select({ drone: d.id }); });
    droneNodes.set(d.id, g);
  }
  moveSymbol(g, d.lon, d.lat);
  const body = g.querySelector(".body");
  body.setAttribute("fill", droneColour(d.id));
  body.setAttribute("d", d.heading === null ? "M0 -8 A8 8 0 1 1 0 8 A8 8 0 1 1 0 -8 Z"
                                             : "M0 -12 L8 8 L0 4 L-8 8 Z");
  body.setAttribute("transform", `rotate(${d.heading || 0})`);
  g.dataset.state = d.state;
  g.dataset.link = d.link;
  g.dataset.battery = d.battery === null ? "" : d.battery.toFixed(0);
  if (d.link === "lost") {
    if (!S.lostAt.has(d.id)) S.lostAt.set(d.id, Date.now() / 1000);
    g.dataset.lostAt = S.lostAt.get(d.id).toFixed(3);
  } else { S.lostAt.delete(d.id); delete g.dataset.lostAt; }
  g.classList.toggle("selected", S.selected && S.selected.drone === d.id);
}
function drawPlanned() {
  const layer = el("layer-planned");
  layer.replaceChildren();
  for (const d of S.drones.values()) {
    const route = S.routes.get(d.id) || [];
    if (d.link === "lost" || d.lat === null || !route.length) continue;
    const pts = [[d.lon, d.lat]];
    for (const id of route) {
      const w = S.waypoints.get(id) || S.passes.get(id);
      if (!w) continue;
      if (w.line) pts.push(...w.line); else pts.push([w.lon, w.lat]);
    }
    const p = node("path", { class: "planned", d: pathOf(pts, false), stroke: droneColour(d.id) }, layer);
    p.dataset.drone = d.id;
  }
}
function drawTracks(ids) {
  const layer = el("layer-tracks");
  for (const id of ids) {
    let p = layer.querySelector(`[data-drone="${CSS.escape(id)}"]`);
    if (!p) { p = node("path", { class: "track" }, layer); p.dataset.drone = id; }
    p.setAttribute("stroke", droneColour(id));
    p.setAttribute("d", pathOf(S.tracks.get(id) || [], false));
  }
}

// -- panels -----------------------------------------------------------------------------
function text(tag, content, cls) {
  const n = document.createElement(tag);
  n.textContent = content;
  if (cls) n.className = cls;
  return n;
}
function drawHeader() {
  const p = S.progress;
  el("mission").textContent = S.mission ? `${S.mission.name} (${S.mission.id})` : "no mission yet";
  const box = el("progress");
  if (!p) return;
  for (const k of ["total", "inspected", "failed", "done", "assigned", "unassigned"]) box.dataset[k] = p[k];
  const pct = (n) => (p.total ? 100 * n / p.total : 0);
  box.querySelector(".fill.inspected").style.width = `${pct(p.inspected)}%`;
  box.querySelector(".fill.failed").style.width = `${pct(p.failed)}%`;
  const unit = p.unit === "pass" ? "passes" : "waypoints";
  box.querySelector(".text").textContent =
    `${p.inspected} / ${p.total} ${unit} inspected · ${p.failed} failed · ` +
    `${p.rejected_captures} captures rejected · ${p.auctions} auctions`;
  const c = S.coverage;
  el("coverage").textContent = c && c.kind === "area"
    ? `coverage ${(100 * c.fraction).toFixed(1)} %` +
      (c.uncovered_m2 !== null ? ` (${c.uncovered_m2.toFixed(0)} m² missing)` : "")
    : "";
}
const droneRows = new Map();
function droneRow(id) {
  let tr = droneRows.get(id);
  if (tr) return tr;
  tr = document.createElement("tr");
  tr.dataset.drone = id;
  const name = document.createElement("td");
  const sw = text("span", "", "swatch");
  name.append(sw, id);
  const batt = document.createElement("td");
  const b = text("span", "", "battery"); b.append(document.createElement("i"));
  batt.append(b, text("span", ""));
  tr.append(name, text("td", "", "state"), batt, text("td", "", "work"), text("td", "", "num"));
  tr.addEventListener("click", () => select({ drone: id }));
  droneRows.set(id, tr);
  return tr;
}
function drawDroneTable() {
  const body = el("drones").querySelector("tbody");
  for (const [id, tr] of droneRows) if (!S.drones.has(id)) { tr.remove(); droneRows.delete(id); }
  for (const d of S.drones.values()) {
    const tr = droneRow(d.id);
    if (tr.parentNode !== body || tr !== body.children[[...S.drones.keys()].indexOf(d.id)]) body.append(tr);
    tr.dataset.state = d.state; tr.dataset.link = d.link;
    const cells = tr.children;
    cells[0].querySelector(".swatch").style.background = droneColour(d.id);
    cells[1].textContent = d.state + (d.link === "silent" ? " (silent)" : "");
    const gauge = cells[2].querySelector(".battery");
    gauge.hidden = d.battery === null;
    gauge.classList.toggle("low", d.battery !== null && d.battery < 30);
    gauge.firstChild.style.width = `${Math.max(0, Math.min(100, d.battery || 0))}%`;
    cells[2].lastChild.textContent = d.battery === null ? "–" : `${d.battery.toFixed(0)} %`;
    cells[3].textContent = d.work || "–";
    cells[4].textContent = `${d.inspected}/${d.inspected + d.assigned}`;
  }
}
function clock(unixSeconds) {
  return new Date(unixSeconds * 1000).toLocaleTimeString([], { hour12: false });
}
const KIND_LABEL = { handoff: "hand-off", rejected: "rejected", auction: "auction" };
function addEvents(events) {
  // Newest first by when it happened (a fact learned late still lands at its time).
  const list = el("events");
  for (const e of events) {
    if (S.events.some((known) => known.seq === e.seq)) continue;
    S.events.push(e);
    const li = document.createElement("li");
    li.dataset.kind = e.kind; li.dataset.seq = e.seq; li.dataset.at = e.at;
    if (e.drone_id) li.dataset.drone = e.drone_id;
    li.append(text("time", clock(e.at)),
              text("span", KIND_LABEL[e.kind] || e.kind, "kind"), text("span", e.text));
    const later = [...list.children].find((other) => Number(other.dataset.at) < e.at);
    list.insertBefore(li, later || null);
  }
  while (list.children.length > MAX_EVENTS_SHOWN) list.lastChild.remove();
  if (S.events.length > MAX_EVENTS_SHOWN) {
    S.events.sort((a, b) => a.seq - b.seq);
    S.events.splice(0, S.events.length - MAX_EVENTS_SHOWN);
  }
}
function select(what) {
  S.selected = what;
  drawDetail();
  for (const g of droneNodes.values()) g.classList.toggle("selected", what && what.drone === g.dataset.droneId);
}
function row(dl, key, value) { dl.append(text("dt", key), text("dd", value)); }
function drawDetail() {
  const box = el("detail"), body = box.querySelector(".body");
  body.replaceChildren();
  const sel = S.selected;
  if (!sel) { box.hidden = true; return; }
  box.hidden = false;
  const dl = document.createElement("dl");
  if (sel.rejection) {
    const r = S.rejections.get(sel.rejection);
    if (!r) { box.hidden = true; return; }
    body.append(text("strong", `Rejected capture of ${r.waypoint_id}`));
    if (r.thumbnail) {
      const img = document.createElement("img");
      img.src = r.thumbnail; img.alt = `capture ${r.capture_id}`;
      body.append(img);
    } else body.append(text("p", "no thumbnail received"));
    row(dl, "why", r.reasons.join("; ") || "no reason given");
    row(dl, "drone", r.drone_id);
    row(dl, "at", clock(r.at));
    row(dl, "capture", r.capture_id);
  } else if (sel.drone) {
    const d = S.drones.get(sel.drone);
    if (!d) { box.hidden = true; return; }
    body.append(text("strong", `Drone ${d.id}`));
    row(dl, "state", d.state);
    const ago = d.heard_at === null ? "" : ` (heard ${Math.max(0, S.generatedAt - d.heard_at).toFixed(1)} s ago)`;
    row(dl, "link", d.link + ago);
    row(dl, "battery", d.battery === null ? "–" : `${d.battery.toFixed(0)} %`);
    row(dl, "position", d.lat === null ? "–" : `${d.lat.toFixed(6)}, ${d.lon.toFixed(6)}, ${d.alt.toFixed(1)} m`);
    row(dl, "heading", d.heading === null ? "–" : `${d.heading.toFixed(0)}°`);
    row(dl, "work", d.work || "–");
    row(dl, "route", (S.routes.get(d.id) || []).join(" → ") || "–");
    row(dl, "flown", `${d.distance_m.toFixed(0)} m`);
    if (d.retired) row(dl, "handed off", d.retired);
  }
  body.append(dl);
}
el("detail-close").addEventListener("click", () => select(null));
svg.addEventListener("click", () => { if (!pointers.size) select(null); });

// -- applying the stream ----------------------------------------------------------------
function keyed(map, items, key) { for (const it of items) map.set(it[key], it); }
function applyTracks(tracks) {
  const ids = [];
  for (const [id, piece] of Object.entries(tracks)) {
    const held = S.tracks.get(id) || [];
    S.tracks.set(id, held.slice(0, piece.start).concat(piece.points));
    ids.push(id);
  }
  return ids;
}
function applyDrones(drones) {
  // Upserts: a snapshot starts from an empty map, an update brings the drones that changed.
  for (const d of drones) { S.drones.set(d.id, d); drawDrone(d); }
  drawPlanned();
  drawDroneTable();
  if (S.selected && S.selected.drone) drawDetail();
}
function applySnapshot(doc) {
  const newMission = !S.mission || !doc.mission || S.mission.id !== doc.mission.id;
  S.mission = doc.mission; S.fleet = doc.fleet_id;
  S.waypoints = new Map(); keyed(S.waypoints, doc.plant.waypoints, "id");
  S.passes = new Map(); keyed(S.passes, doc.plant.passes, "id");
  S.tables = doc.plant.tables;
  S.rejections = new Map(); keyed(S.rejections, doc.rejections, "capture_id");
  S.footprints = new Map(); keyed(S.footprints, doc.footprints, "capture_id");
  S.gaps = doc.gaps; S.progress = doc.progress; S.coverage = doc.coverage;
  S.drones = new Map();
  for (const d of doc.drones) S.drones.set(d.id, d);
  S.routes = new Map(Object.entries(doc.routes));
  S.generatedAt = doc.generated_at;
  S.tracks = new Map();
  if (newMission || !S.origin) S.origin = chooseOrigin(doc);
  wpNodes.clear(); rejNodes.clear();
  for (const g of droneNodes.values()) g.remove();
  droneNodes.clear();
  if (S.origin) {
    drawStatic();
    drawTracks(applyTracks(doc.tracks));
    applyDrones(doc.drones);
    if (!V.fitted || newMission) fit();
  }
  addEvents(doc.events);
  drawHeader();
  if (doc.ended) ended();
}
function applyUpdate(doc) {
  if (!S.mission || doc.mission_id !== S.mission.id) return;  // a snapshot is on its way
  for (const w of doc.waypoints) { S.waypoints.set(w.id, w); drawWaypoint(w); }
  for (const p of doc.passes) { S.passes.set(p.id, p); drawPass(p); }
  for (const r of doc.rejections) { S.rejections.set(r.capture_id, r); drawRejection(r); }
  for (const f of doc.footprints) { S.footprints.set(f.capture_id, f); drawFootprint(f); }
  if (doc.gaps !== null) { S.gaps = doc.gaps; drawGaps(); }
  S.progress = doc.progress; S.coverage = doc.coverage; S.generatedAt = doc.generated_at;
  for (const [id, route] of Object.entries(doc.routes)) S.routes.set(id, route);
  drawTracks(applyTracks(doc.tracks));
  applyDrones(doc.drones);
  addEvents(doc.events);
  drawHeader();
}

// -- the stream: reconnects by itself ---------------------------------------------------
let source = null, lastMessage = 0, failures = 0;
function setLink(state, label) {
  const l = el("link");
  l.dataset.state = state;
  l.textContent = label || state;
}
function ended() {
  S.ended = true;
  if (source) source.close();
  setLink("ended", "mission feed ended");
}
function connect() {
  if (S.ended) return;
  if (source) source.close();
  setLink(failures ? "reconnecting" : "connecting", failures ? "reconnecting…" : "connecting…");
  source = new EventSource("/api/stream");
  lastMessage = Date.now();
  const on = (name, fn) => source.addEventListener(name, (e) => {
    lastMessage = Date.now(); failures = 0;
    if (!S.ended) setLink("live");
    fn(JSON.parse(e.data));
  });
  on("snapshot", applySnapshot);
  on("update", applyUpdate);
  on("end", (doc) => { applySnapshot(doc); ended(); });
  source.onerror = () => {
    if (S.ended) return;
    setLink("reconnecting", "reconnecting…");
    if (source.readyState === EventSource.CLOSED) retry();
  };
}
function retry() {
  const wait = RETRY_MS[Math.min(failures, RETRY_MS.length - 1)];
  failures += 1;
  setTimeout(async () => {
    try {  // the stream cannot tell why it was refused; a plain request can
      const probe = await fetch("/api/config", { cache: "no-store" });
      if (probe.status === 401 || probe.status === 403) {
        setLink("denied", "access token refused: open the URL the server printed");
        retry();
        return;
      }
    } catch (_) { /* not answering yet: the stream will say so */ }
    connect();
  }, wait);
}
setInterval(() => {
  if (!S.ended && source && Date.now() - lastMessage > STALE_MS) { source.close(); retry(); lastMessage = Date.now(); }
}, 1000);

async function start() {
  const url = new URL(location.href);
  if (url.searchParams.has("token")) {  // the server keeps it in a cookie from now on
    url.searchParams.delete("token");
    history.replaceState(null, "", url.pathname + url.search + url.hash);
  }
  try {
    const config = await (await fetch("/api/config")).json();
    S.tiles = config.tiles || null;
  } catch (_) { S.tiles = null; }
  applyView();
  connect();
}
start();
