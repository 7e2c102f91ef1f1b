// sailfleet monitor page: fleet state from /api/state, live updates from /api/events (SSE), drawn on a canvas
// in a local East/North frame (metres) around the fleet. No library, no network beyond the monitor itself
// (optional map tiles only when the monitor was started with --tile-url).
//
// Projection (display only): equirectangular at the view origin (x = R dlon cos(lat0), y = R dlat), accurate
// to well under a pixel over the few kilometres a fleet covers. Contact boxes are drawn in their own tangent
// frame (ContactBox.origin_*), placed by projecting that origin: the same approximation.
"use strict";

const R_M = 6371000.0;
const DEG = Math.PI / 180;
const MODE_COLOURS = { follow: "#4fb3ff", anchor: "#ffae42", evade: "#e67be6", hold: "#a7b4bf", done: "#58d68d" };

const app = {
  state: null, config: {}, tracks: new Map(), updates: 0, origin: null,
  view: { cx: 0, cy: 0, mpp: 5, auto: true }, tiles: new Map(), clockOffset: null,
};
window.sailfleet = app;  // for debugging and for the browser test

const canvas = document.getElementById("map");
const ctx = canvas.getContext("2d");

// -- projection -------------------------------------------------------------------------------------------
function enu(lat, lon) {
  const o = app.origin;
  return [R_M * (lon - o.lon) * DEG * Math.cos(o.lat * DEG), R_M * (lat - o.lat) * DEG];
}
function latlon(x, y) {
  const o = app.origin;
  return [o.lat + y / R_M / DEG, o.lon + x / (R_M * Math.cos(o.lat * DEG)) / DEG];
}
function screen(x, y) {
  const v = app.view;
  return [canvas.width / 2 + (x - v.cx) / v.mpp, canvas.height / 2 - (y - v.cy) / v.mpp];
}
function world(px, py) {
  const v = app.view;
  return [v.cx + (px - canvas.width / 2) * v.mpp, v.cy - (py - canvas.height / 2) * v.mpp];
}

// -- data -------------------------------------------------------------------------------------------------
function boats() { return app.state ? Object.values(app.state.boats) : []; }

function everyPoint() {
  const pts = [];
  for (const b of boats()) {
    if (b.status) pts.push([b.status.lat_deg, b.status.lon_deg]);
    if (b.mission) for (const w of b.mission.waypoints) pts.push([w.lat_deg, w.lon_deg]);
    const tr = app.tracks.get(b.boat_id);
    if (tr) for (const p of tr.points) pts.push([p[1], p[2]]);
  }
  const c = app.state && app.state.contacts;
  if (c) for (const k of c.contacts) pts.push([k.lat_deg, k.lon_deg]);
  return pts;
}

function fit() {
  const pts = everyPoint();
  if (!pts.length) return;
  if (!app.origin) {
    const lat = pts.reduce((s, p) => s + p[0], 0) / pts.length;
    const lon = pts.reduce((s, p) => s + p[1], 0) / pts.length;
    app.origin = { lat, lon };
  }
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const p of pts) {
    const [x, y] = enu(p[0], p[1]);
    x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
  }
  const w = Math.max(x1 - x0, 200), h = Math.max(y1 - y0, 200);
  app.view.cx = (x0 + x1) / 2; app.view.cy = (y0 + y1) / 2;
  app.view.mpp = 1.15 * Math.max(w / canvas.width, h / canvas.height);
}

async function fetchJson(url) {
  const r = await fetch(url, { cache: "no-store" });
  if (!r.ok) throw new Error(url + ": " + r.status);
  return r.json();
}

async function loadTrack(id, epoch) {
  try {
    const tr = await fetchJson("/api/boats/" + encodeURIComponent(id) + "/track");
    app.tracks.set(id, { epoch: tr.epoch, points: tr.points });
  } catch (e) { app.tracks.set(id, { epoch, points: [] }); }
  draw();
}

function applyState(s) {
  app.state = s;
  if (s.server && s.server.now_s) app.clockOffset = s.server.now_s - Date.now() / 1000;
  for (const b of boats()) {
    const tr = app.tracks.get(b.boat_id);
    if (!tr || tr.epoch !== b.track_epoch) {
      app.tracks.set(b.boat_id, { epoch: b.track_epoch, points: [] });
      loadTrack(b.boat_id, b.track_epoch);
    } else if (b.status) {
      const last = tr.points[tr.points.length - 1];
      if (!last || b.status.t > last[0]) tr.points.push([b.status.t, b.status.lat_deg, b.status.lon_deg]);
      const max = app.config.track_max_points || 21600;
      if (tr.points.length > max) tr.points.splice(0, tr.points.length - max);
    }
  }
  if (app.view.auto || !app.origin) fit();
  renderPanels();
  draw();
  document.body.dataset.ready = "1";
}

// A contact is shown by the name of its AIS static reports (types 5, 24A) when one came, by its MMSI otherwise.
function contactLabel(c) { return c.name ? c.name : String(c.mmsi); }
function contactsByMmsi() {
  const m = new Map();
  if (app.state && app.state.contacts) for (const c of app.state.contacts.contacts) m.set(c.mmsi, c);
  return m;
}
function threatText(mmsi, known) {
  const c = known.get(mmsi);
  return c && c.name ? c.name + " (" + mmsi + ")" : String(mmsi);
}

// -- panels (also the DOM the browser test reads) ---------------------------------------------------------
function el(tag, attrs, text) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") e.className = v; else if (k.startsWith("data-")) e.setAttribute(k, v); else e[k] = v;
  }
  if (text !== undefined) e.textContent = text;
  return e;
}
function fmt(x, d) { return x === null || x === undefined ? "-" : Number(x).toFixed(d); }

// A boat whose last status arrived more than this long ago (monitor wall clock) is shown stale.
const STALE_S = 5;
function staleFor(b) {
  // The monitor's clock now, from its last push plus the local time elapsed since (no push when nothing changes).
  const now = app.clockOffset === null ? null : Date.now() / 1000 + app.clockOffset;
  if (!b.status || now === null || b.status_rx_s === null) return 0;
  const age = now - b.status_rx_s;
  return age > STALE_S ? age : 0;
}

function verdictState(b) {
  const v = b.verdict;
  if (!v) return { text: "-", cls: "stale", live: false };
  const expired = b.status && v.valid_until < b.status.t;
  const text = (v.proven_safe ? "safe" : "UNSAFE") + " / " + v.action + (expired ? " (expired)" : "");
  return { text, cls: expired ? "stale" : (v.proven_safe ? "safe" : "unsafe"), live: !expired };
}

function renderPanels() {
  const s = app.state;
  const tbody = document.querySelector("#boats tbody");
  tbody.replaceChildren();
  let missions = 0, tmax = null;
  for (const b of boats()) {
    const st = b.status;
    if (b.mission) missions += 1;
    const vs = verdictState(b);
    const row = el("tr", {
      "data-boat": b.boat_id, "data-t": st ? st.t : "", "data-lat": st ? st.lat_deg : "",
      "data-lon": st ? st.lon_deg : "", "data-heading": st ? st.heading_deg : "", "data-mode": st ? st.mode : "",
      "data-mission": b.mission ? b.mission.mission_id : "", "data-action": b.verdict ? b.verdict.action : "",
      "data-safe": b.verdict ? String(b.verdict.proven_safe) : "", "data-stale": String(staleFor(b) > 0),
    });
    const legs = b.mission ? b.mission.waypoints.length - 1 : 0;
    row.append(el("td", {}, b.boat_id),
      el("td", { class: st && !staleFor(b) ? "m-" + st.mode : "stale" },
        st ? st.mode + (staleFor(b) ? " (silent " + Math.round(staleFor(b)) + " s)" : "") : "no status"),
      el("td", {}, st ? Math.min(st.leg_index + 1, legs || st.leg_index + 1) + "/" + (legs || "?") : "-"),
      el("td", {}, st ? fmt(st.cross_track_m, 1) : "-"),
      el("td", {}, st ? fmt(st.sog_mps, 2) : "-"),
      el("td", {}, st ? fmt(st.heading_deg, 0) : "-"),
      el("td", { class: vs.cls }, vs.text));
    tbody.append(row);
    if (st) tmax = tmax === null ? st.t : Math.max(tmax, st.t);
  }
  document.getElementById("boats-count").textContent = boats().length;
  document.getElementById("missions-count").textContent = missions;
  document.getElementById("sim-t").textContent = tmax === null ? "-" : tmax.toFixed(1);

  const vl = document.getElementById("verdicts");
  vl.replaceChildren();
  const known = contactsByMmsi();
  for (const b of boats()) {
    if (!b.verdict) continue;
    const v = b.verdict, vs = verdictState(b);
    const threats = v.threats.length ? " threats " + v.threats.map(m => threatText(m, known)).join(", ") : "";
    const course = v.evade_course_deg !== null ? " evade " + fmt(v.evade_course_deg, 0) + "°" : "";
    vl.append(el("li", { class: vs.cls, "data-boat": b.boat_id, "data-threats": v.threats.join(",") },
      b.boat_id + ": " + vs.text + course + threats + " (horizon " + fmt(v.horizon_s, 0) + " s)"));
  }

  const sl = document.getElementById("services");
  sl.replaceChildren();
  for (const sv of s.services) {
    sl.append(el("li", { class: sv.alive ? "" : "gone", "data-key": sv.key, "data-alive": String(sv.alive) },
      sv.role + " / " + sv.id));
  }

  // Each traffic service's health (traffic/health/{id}): "late" once nothing came for 3 of its 2 s reports.
  const hl = document.getElementById("health");
  hl.replaceChildren();
  const now = Date.now() / 1000;
  for (const h of Object.values(s.traffic_health || {})) {
    const late = now - h.rx_s > 6;
    const bad = h.boats_without_verdict > 0 || h.failed_cycles > 0 || late;
    const kinds = Object.entries(h.counters).map(([k, n]) => k + " " + n).join(", ");
    hl.append(el("li", {
      class: bad ? "unsafe" : "safe", "data-service": h.service_id, "data-cycles": h.cycles,
      "data-boats": h.boats, "data-without-verdict": h.boats_without_verdict, "data-late": String(late),
    }, h.service_id + ": " + h.cycles + " cycles" + (h.failed_cycles ? " (" + h.failed_cycles + " failed)" : "") +
      ", last t " + fmt(h.last_cycle_t, 1) + " in " + fmt(h.last_cycle_ms, 0) + " ms" +
      (h.last_cycle_delay_s == null ? "" : ", published " + fmt(h.last_cycle_delay_s, 1) + " s after its t") +
      (h.late_cycles ? " (" + h.late_cycles + " late)" : "") + "; boats " + h.boats +
      ", without verdict " + h.boats_without_verdict + ", without wind " + h.boats_without_wind +
      "; contacts " + h.contacts + " (" + h.stale_contacts + " stale)" + (late ? "; silent " +
      Math.round(now - h.rx_s) + " s" : "") + (kinds ? "; " + kinds : "")));
  }

  // Encounter events (encounters/{source}), newest first: the closest point of approach of every pair.
  const el_ = document.getElementById("encounters");
  el_.replaceChildren();
  const rankCls = { collision: "unsafe", near_miss: "unsafe", encounter: "" };
  for (const e of s.encounters || []) {
    const other = e.b.kind === "boat" ? e.b.id : (e.b.name || e.b.id);
    const where = e.a.bearing_deg === null ? "" : " bearing " + fmt(e.a.bearing_deg, 0) + "°";
    const passed = e.a.other_passed ? ", passed " + e.a.other_passed : "";
    el_.append(el("li", {
      class: rankCls[e.rank], "data-source": e.source, "data-rank": e.rank, "data-a": e.a.id, "data-b": e.b.id,
      "data-distance": e.distance_m, "data-t-cpa": e.t_cpa,
    }, e.rank.replace("_", " ") + ": " + e.a.id + " / " + other + " " + fmt(e.distance_m, 0) + " m at t " +
      fmt(e.t_cpa, 0) + where + passed + " (" + e.source + ")"));
  }

  const cl = document.getElementById("contacts");
  cl.replaceChildren();
  const contacts = s.contacts ? s.contacts.contacts : [];
  document.getElementById("contacts-count").textContent = contacts.length;
  const threats = new Set();
  for (const b of boats()) if (b.verdict && verdictState(b).live) for (const m of b.verdict.threats) threats.add(m);
  for (const c of contacts) {
    cl.append(el("li", { class: threats.has(c.mmsi) ? "unsafe" : "", "data-mmsi": c.mmsi,
      "data-name": c.name || "", title: "MMSI " + c.mmsi },
      contactLabel(c) + (c.name ? " (" + c.mmsi + ")" : "") + "  " + fmt(c.sog_mps, 1) + " m/s  " + fmt(c.cog_deg, 0) + "°  age " + fmt(c.age_s, 0) + " s"));
  }

  const srv = document.getElementById("server");
  srv.replaceChildren();
  const info = s.server || {};
  const bad = info.bad_input || {};
  const badText = Object.keys(bad).length ? Object.entries(bad).map(([k, n]) => k + " " + n).join(", ") : "none";
  srv.append(el("li", {}, "bad input: " + badText));
  if (info.recorder) srv.append(el("li", {}, "recording " + info.recorder.db + " (run " + info.recorder.run +
    "): " + info.recorder.written + " rows" + (info.recorder.dropped ? ", " + info.recorder.dropped + " dropped" : "")));
  srv.append(el("li", {}, "received: " + Object.entries(s.received).map(([k, n]) => k + " " + n).join(", ")));
}

// -- drawing ----------------------------------------------------------------------------------------------
function resize() {
  const r = canvas.getBoundingClientRect();
  const w = Math.max(1, Math.round(r.width)), h = Math.max(1, Math.round(r.height));
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; if (app.view.auto) fit(); }
}

function path(points) {
  ctx.beginPath();
  points.forEach((p, i) => { const [sx, sy] = screen(p[0], p[1]); if (i) ctx.lineTo(sx, sy); else ctx.moveTo(sx, sy); });
}

function drawTiles() {
  const url = app.config.tile_url;
  if (!url || !app.origin) return;
  const lat0 = app.origin.lat;
  const z = Math.max(0, Math.min(19, Math.round(Math.log2(156543.03 * Math.cos(lat0 * DEG) / app.view.mpp))));
  const n = 2 ** z;
  const tx = lon => (lon + 180) / 360 * n;
  const ty = lat => (1 - Math.log(Math.tan(lat * DEG) + 1 / Math.cos(lat * DEG)) / Math.PI) / 2 * n;
  const lonOf = x => x / n * 360 - 180;
  const latOf = y => Math.atan(Math.sinh(Math.PI * (1 - 2 * y / n))) / DEG;
  const [la0, lo0] = latlon(...world(0, canvas.height)), [la1, lo1] = latlon(...world(canvas.width, 0));
  const xa = Math.floor(tx(lo0)), xb = Math.floor(tx(lo1)), ya = Math.floor(ty(la1)), yb = Math.floor(ty(la0));
  if ((xb - xa + 1) * (yb - ya + 1) > 64) return;
  for (let x = xa; x <= xb; x++) for (let y = ya; y <= yb; y++) {
    if (y < 0 || y >= n) continue;
    const src = url.replace("{z}", z).replace("{x}", ((x % n) + n) % n).replace("{y}", y);
    let img = app.tiles.get(src);
    if (!img) { img = new Image(); img.onload = draw; img.src = src; app.tiles.set(src, img); }
    if (!img.complete || !img.naturalWidth) continue;
    const [sx0, sy0] = screen(...enu(latOf(y), lonOf(x))), [sx1, sy1] = screen(...enu(latOf(y + 1), lonOf(x + 1)));
    ctx.drawImage(img, sx0, sy0, sx1 - sx0, sy1 - sy0);
  }
}

function drawMission(b) {
  const m = b.mission;
  const pts = m.waypoints.map(w => enu(w.lat_deg, w.lon_deg));
  ctx.save();
  ctx.lineCap = "butt"; ctx.lineJoin = "round";
  ctx.strokeStyle = "rgba(79,179,255,0.16)"; ctx.lineWidth = Math.max(1, 2 * m.corridor_m / app.view.mpp);
  path(pts); ctx.stroke();                       // the corridor: |e| <= r on each side of the line
  ctx.strokeStyle = "rgba(223,232,239,0.55)"; ctx.lineWidth = 1; ctx.setLineDash([6, 4]);
  path(pts); ctx.stroke();
  ctx.setLineDash([]);
  const leg = b.status ? b.status.leg_index : -1;
  if (leg >= 0 && leg + 1 < pts.length) {
    ctx.strokeStyle = "rgba(255,255,255,0.9)"; ctx.lineWidth = 2; path([pts[leg], pts[leg + 1]]); ctx.stroke();
  }
  ctx.fillStyle = "#dfe8ef";
  for (const p of pts) { const [sx, sy] = screen(p[0], p[1]); ctx.fillRect(sx - 3, sy - 3, 6, 6); }
  ctx.restore();
}

function drawBoat(b) {
  const st = b.status;
  const [x, y] = enu(st.lat_deg, st.lon_deg);
  const [sx, sy] = screen(x, y);
  const h = st.heading_deg * DEG, ux = Math.sin(h), uy = -Math.cos(h);  // screen y points down
  const size = 11;
  ctx.save();
  if (staleFor(b)) ctx.globalAlpha = 0.4;
  ctx.fillStyle = MODE_COLOURS[st.mode] || "#fff"; ctx.strokeStyle = "#0f1c26"; ctx.lineWidth = 1.5;
  ctx.beginPath();
  ctx.moveTo(sx + ux * size, sy + uy * size);
  ctx.lineTo(sx - ux * size * 0.6 - uy * size * 0.5, sy - uy * size * 0.6 + ux * size * 0.5);
  ctx.lineTo(sx - ux * size * 0.6 + uy * size * 0.5, sy - uy * size * 0.6 - ux * size * 0.5);
  ctx.closePath(); ctx.fill(); ctx.stroke();
  const vs = verdictState(b);
  if (b.verdict && vs.live) {
    ctx.strokeStyle = b.verdict.proven_safe ? "#58d68d" : "#ff5f56"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(sx, sy, size + 5, 0, 2 * Math.PI); ctx.stroke();
    if (b.verdict.action === "evade" && b.verdict.evade_course_deg !== null) {  // the course to steer away
      const c = b.verdict.evade_course_deg * DEG;
      ctx.setLineDash([5, 3]); ctx.beginPath(); ctx.moveTo(sx, sy);
      ctx.lineTo(sx + Math.sin(c) * 60, sy - Math.cos(c) * 60); ctx.stroke(); ctx.setLineDash([]);
    }
  }
  ctx.restore();
  labels.push({ key: "boat:" + b.boat_id, kind: "boat", id: b.boat_id, text: b.boat_id + " " + st.mode,
    title: "boat " + b.boat_id + (st.mmsi ? ", MMSI " + st.mmsi : ""), sx, sy, r: size + 5,
    faded: staleFor(b) > 0 });
}

function contactBox(c, t) {
  // m(t) = a (t - t0) + b, each coordinate an interval: the box of possible positions at time t.
  const bx = c.box, dt = t - bx.t0;
  const lo = k => bx.b_m[k][0] + Math.min(bx.a_mps[k][0] * dt, bx.a_mps[k][1] * dt);
  const hi = k => bx.b_m[k][1] + Math.max(bx.a_mps[k][0] * dt, bx.a_mps[k][1] * dt);
  const [ox, oy] = enu(bx.origin_lat_deg, bx.origin_lon_deg);
  return [ox + lo(0), oy + lo(1), ox + hi(0), oy + hi(1)];
}

function drawContacts() {
  const snap = app.state.contacts;
  if (!snap) return;
  const threats = new Map();
  for (const b of boats()) {
    if (b.verdict && b.status && verdictState(b).live) for (const m of b.verdict.threats) {
      if (!threats.has(m)) threats.set(m, []);
      threats.get(m).push(b.status);
    }
  }
  const boxes = document.getElementById("show-boxes").checked;
  for (const c of snap.contacts) {
    const [x, y] = enu(c.lat_deg, c.lon_deg);
    const [sx, sy] = screen(x, y);
    const threat = threats.has(c.mmsi);
    ctx.save();
    if (boxes) {
      const [x0, y0, x1, y1] = contactBox(c, snap.t);
      const [a0, b0] = screen(x0, y1), [a1, b1] = screen(x1, y0);
      ctx.fillStyle = threat ? "rgba(255,95,86,0.18)" : "rgba(255,174,66,0.12)";
      ctx.strokeStyle = threat ? "#ff5f56" : "rgba(255,174,66,0.7)"; ctx.lineWidth = 1;
      ctx.fillRect(a0, b0, Math.max(1, a1 - a0), Math.max(1, b1 - b0));
      ctx.strokeRect(a0, b0, Math.max(1, a1 - a0), Math.max(1, b1 - b0));
    }
    if (threat) {
      ctx.strokeStyle = "#ff5f56"; ctx.setLineDash([4, 4]);
      for (const st of threats.get(c.mmsi)) {
        const [bx, by] = screen(...enu(st.lat_deg, st.lon_deg));
        ctx.beginPath(); ctx.moveTo(sx, sy); ctx.lineTo(bx, by); ctx.stroke();
      }
      ctx.setLineDash([]);
    }
    ctx.fillStyle = threat ? "#ff5f56" : "#ffae42";
    ctx.beginPath(); ctx.arc(sx, sy, 4, 0, 2 * Math.PI); ctx.fill();
    if (c.cog_deg !== null && c.sog_mps) {   // a 60 s vector along the reported course
      const h = c.cog_deg * DEG, len = c.sog_mps * 60 / app.view.mpp;
      ctx.strokeStyle = ctx.fillStyle; ctx.beginPath(); ctx.moveTo(sx, sy);
      ctx.lineTo(sx + Math.sin(h) * len, sy - Math.cos(h) * len); ctx.stroke();
    }
    ctx.restore();
    labels.push({ key: "contact:" + c.mmsi, kind: "contact", id: String(c.mmsi), text: contactLabel(c),
      title: "MMSI " + c.mmsi + (c.name ? " (" + c.name + ")" : ""), sx, sy, r: 5, threat });
  }
}

function drawScale() {
  const target = 120 * app.view.mpp;
  const p = 10 ** Math.floor(Math.log10(target));
  const len = [5, 2, 1].map(k => k * p).find(v => v <= target) || p;
  document.getElementById("scale").textContent = "▏" + "─".repeat(8) + "▕ " +
    (len >= 1000 ? len / 1000 + " km" : len + " m") + " ≈ " + Math.round(len / app.view.mpp) + " px; North up";
}

function draw() {
  resize();
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (!app.state || !app.origin) return;
  drawTiles();
  for (const b of boats()) if (b.mission) drawMission(b);
  for (const b of boats()) {
    const tr = app.tracks.get(b.boat_id);
    if (!tr || tr.points.length < 2) continue;
    ctx.strokeStyle = (MODE_COLOURS[b.status ? b.status.mode : "hold"] || "#fff") + "aa"; ctx.lineWidth = 1.5;
    path(tr.points.map(p => enu(p[1], p[2]))); ctx.stroke();
  }
  labels = [];
  drawContacts();
  for (const b of boats()) if (b.status) drawBoat(b);
  drawScale();
  placeLabels(labels);
}

// -- labels -----------------------------------------------------------------------------------------------
// Labels are HTML boxes over the canvas (the title gives the MMSI on hover), placed greedily so that no two
// overlap: our boats first, then threatening contacts, then the others; each tries a few spots around its
// point, preferring ones that cover no other marker; a label that finds no free spot is left out (counted
// in the legend) until a zoom makes room. A uniform grid of cells makes each test cost a few box checks.
const LABEL_H = 15, LABEL_PAD = 3, LABEL_CELL = 64;
let labels = [];
const labelLayer = document.getElementById("labels");
const labelNodes = new Map();

function overlaps(a, b) { return a.x < b.x + b.w && b.x < a.x + a.w && a.y < b.y + b.h && b.y < a.y + a.h; }

class BoxGrid {
  constructor() { this.cells = new Map(); }
  *near(b) {
    for (let i = Math.floor(b.x / LABEL_CELL); i <= Math.floor((b.x + b.w) / LABEL_CELL); i++)
      for (let j = Math.floor(b.y / LABEL_CELL); j <= Math.floor((b.y + b.h) / LABEL_CELL); j++) {
        const cell = this.cells.get(i + "," + j);
        if (cell) yield* cell;
      }
  }
  hits(b, own) {  // does b overlap a box here (other than own's marker)?
    for (const o of this.near(b)) if ((own === undefined || o.owner !== own) && overlaps(o, b)) return true;
    return false;
  }
  add(b) {
    for (let i = Math.floor(b.x / LABEL_CELL); i <= Math.floor((b.x + b.w) / LABEL_CELL); i++)
      for (let j = Math.floor(b.y / LABEL_CELL); j <= Math.floor((b.y + b.h) / LABEL_CELL); j++) {
        const k = i + "," + j;
        if (!this.cells.has(k)) this.cells.set(k, []);
        this.cells.get(k).push(b);
      }
  }
}

function placeLabels(requests) {
  const W = canvas.width, H = canvas.height;
  const rank = q => q.kind === "boat" ? 0 : q.threat ? 1 : 2;
  const order = requests.filter(q => q.sx > -50 && q.sx < W + 50 && q.sy > -50 && q.sy < H + 50)
    .sort((a, b) => rank(a) - rank(b));
  const markers = new BoxGrid(), placed = new BoxGrid();
  const cr = canvas.getBoundingClientRect();
  for (const id of ["legend", "scale"]) {  // the map's own captions stay readable
    const r = document.getElementById(id).getBoundingClientRect();
    if (r.width) placed.add({ x: r.left - cr.left, y: r.top - cr.top, w: r.width, h: r.height });
  }
  for (const q of order) markers.add({ x: q.sx - q.r, y: q.sy - q.r, w: 2 * q.r, h: 2 * q.r, owner: q.key });
  const shown = [];
  let hidden = 0;
  for (const q of order) {
    ctx.font = (q.kind === "boat" ? "600 " : "") + "11px system-ui, sans-serif";  // as style.css draws it
    const w = Math.ceil(ctx.measureText(q.text).width) + 2 * LABEL_PAD, h = LABEL_H, g = q.r + 2;
    const spots = [[g, -h + 2], [g, -2], [-g - w, -h + 2], [-g - w, -2], [-w / 2, -g - h], [-w / 2, g],
      [g, -h - g], [g, g], [-g - w, -h - g], [-g - w, g]];
    const boxes = spots.map(([dx, dy]) => ({ x: Math.round(q.sx + dx), y: Math.round(q.sy + dy), w, h }))
      .filter(b => b.x >= 0 && b.y >= 0 && b.x + b.w <= W && b.y + b.h <= H);
    const free = boxes.filter(b => !placed.hits(b));
    const box = free.find(b => !markers.hits(b, q.key)) || free[0];
    if (!box) { hidden += 1; continue; }
    placed.add(box);
    shown.push({ ...box, key: q.key, kind: q.kind, id: q.id, text: q.text, title: q.title, q });
  }
  const keep = new Set(shown.map(l => l.key));
  for (const [k, node] of labelNodes) if (!keep.has(k)) { node.remove(); labelNodes.delete(k); }
  for (const l of shown) {
    let node = labelNodes.get(l.key);
    if (!node) { node = el("span", {}); labelLayer.append(node); labelNodes.set(l.key, node); }
    node.className = "label " + l.kind + (l.q.threat ? " threat" : "") + (l.q.faded ? " faded" : "");
    node.textContent = l.text; node.title = l.title;
    node.dataset.kind = l.kind; node.dataset.id = l.id;
    if (l.kind === "contact") node.dataset.mmsi = l.id; else node.dataset.boat = l.id;
    Object.assign(node.style, { left: l.x + "px", top: l.y + "px", width: l.w + "px", height: l.h + "px" });
  }
  app.labels = shown.map(({ q, ...l }) => l);
  app.labelsHidden = hidden;
  const note = document.getElementById("labels-hidden");
  note.textContent = hidden ? hidden + " label" + (hidden > 1 ? "s" : "") + " hidden: zoom in" : "";
}

// -- interaction ------------------------------------------------------------------------------------------
// On the map area, labels included (they sit over the canvas): drag pans, the wheel zooms at the pointer.
const mapWrap = document.getElementById("map-wrap");
function onCanvas(e) { const r = canvas.getBoundingClientRect(); return [e.clientX - r.left, e.clientY - r.top]; }
let drag = null;
mapWrap.addEventListener("mousedown", e => { drag = [e.clientX, e.clientY]; app.view.auto = false; });
window.addEventListener("mouseup", () => { drag = null; });
window.addEventListener("mousemove", e => {
  if (!drag) return;
  app.view.cx -= (e.clientX - drag[0]) * app.view.mpp; app.view.cy += (e.clientY - drag[1]) * app.view.mpp;
  drag = [e.clientX, e.clientY]; draw();
});
canvas.addEventListener("mousemove", e => {  // hovering a marker names it, labelled or not
  if (drag) return;
  const [px, py] = onCanvas(e);
  let best = null, d2 = 144;
  for (const q of labels) {
    const d = (q.sx - px) ** 2 + (q.sy - py) ** 2;
    if (d < d2) { d2 = d; best = q; }
  }
  canvas.title = best ? best.text + " - " + best.title : "";
});
mapWrap.addEventListener("wheel", e => {
  e.preventDefault(); app.view.auto = false;
  const [wx, wy] = world(...onCanvas(e)), k = Math.exp(e.deltaY * 0.0015);
  app.view.mpp *= k; app.view.cx = wx - (wx - app.view.cx) * k; app.view.cy = wy - (wy - app.view.cy) * k; draw();
}, { passive: false });
document.getElementById("fit").addEventListener("click", () => { app.view.auto = true; fit(); draw(); });
document.getElementById("show-boxes").addEventListener("change", draw);
window.addEventListener("resize", draw);

// -- the push stream and its fallback ----------------------------------------------------------------------
// EventSource reconnects by itself every `retry` (the server's sse_retry_s). While the stream is down the page
// says since when and how old its state is, and polls /api/state at the same period, so that a proxy that
// breaks streaming, or a stream that keeps failing, still leaves a page that updates.
const stream = { state: "connecting", lostAt: null, lastStateMs: null, poll: null, pollOk: null, polls: 0, es: null };
app.stream = stream;

function hhmmss(ms) { return new Date(ms).toTimeString().slice(0, 8); }
function retryS() { return app.config.sse_retry_s || 2; }

function renderLink() {
  const link = document.getElementById("link");
  link.dataset.state = stream.state;
  if (stream.state === "live") {
    link.textContent = "live"; link.className = "link up"; link.title = "server push (SSE) connected";
    return;
  }
  link.className = "link down";
  if (stream.state === "connecting") {
    link.textContent = "connecting to the push stream (/api/events)...";
    return;
  }
  const age = stream.lastStateMs === null ? "no state yet" :
    "last state " + Math.round((Date.now() - stream.lastStateMs) / 1000) + " s old";
  const polled = stream.pollOk === null ? "" : stream.pollOk ? "; polling /api/state" :
    "; /api/state unreachable too: is the monitor running?";
  link.textContent = "push stream lost at " + hhmmss(stream.lostAt) + ", retrying every " + retryS() + " s; " +
    age + polled;
  link.title = "the server push (SSE, /api/events) is down; the browser reconnects by itself";
}

async function pollOnce() {
  try {
    const s = await fetchJson("/api/state");
    if (stream.state === "live") return;
    stream.pollOk = true; stream.polls += 1; stream.lastStateMs = Date.now();
    applyState(s);
  } catch (e) { stream.pollOk = false; }
  renderLink();
}

function openStream() {
  const es = new EventSource("/api/events");
  stream.es = es;
  es.onopen = () => {
    stream.state = "live"; stream.lostAt = null; stream.pollOk = null;
    if (stream.poll !== null) { clearInterval(stream.poll); stream.poll = null; }
    renderLink();
  };
  es.onerror = () => {
    if (stream.state !== "lost") { stream.state = "lost"; stream.lostAt = Date.now(); }
    if (stream.poll === null) stream.poll = setInterval(pollOnce, retryS() * 1000);
    // A stream the browser gave up on (an HTTP error, a wrong content type) is opened again by hand.
    if (es.readyState === EventSource.CLOSED) setTimeout(() => { if (stream.es === es) openStream(); }, retryS() * 1000);
    renderLink();
  };
  es.addEventListener("state", ev => {
    app.updates += 1; stream.lastStateMs = Date.now();
    document.getElementById("updates").textContent = app.updates;
    applyState(JSON.parse(ev.data));
  });
}

// -- start ------------------------------------------------------------------------------------------------
async function start() {
  try { app.config = await fetchJson("/api/config"); } catch (e) { app.config = {}; }
  try { applyState(await fetchJson("/api/state")); stream.lastStateMs = Date.now(); } catch (e) { /* the stream brings it */ }
  renderLink();
  openStream();
}
// Re-render now and then without a push: a silent boat must turn stale on the page, the state's age grow.
setInterval(() => { if (app.state) { renderPanels(); draw(); } renderLink(); }, 1000);
start();
