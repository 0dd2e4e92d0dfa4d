// mortar view: draws the state the server sends (map, wall, Gantt, vehicles, events).
// Live: one state per server-sent event from /events.  Replay: /state?t=... per slider move.
"use strict";

const COLOURS = { red: "#d64541", green: "#3a9d4f", blue: "#3567c8", orange: "#f08c1a" };
const VEHICLE_COLOURS = ["#7b2cbf", "#0077b6", "#e85d04", "#2b9348", "#c9184a", "#495057"];
const SVG = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);
const esc = (s) => String(s ?? "").replace(/[&<>"']/g,
  (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]));
const fmt = (x, d = 1) => (x === null || x === undefined || Number.isNaN(x)) ? "–" : Number(x).toFixed(d);

let last = null;              // the last state drawn
const vehicleColour = {};

function colourOf(agent) {
  if (!(agent in vehicleColour)) {
    vehicleColour[agent] = VEHICLE_COLOURS[Object.keys(vehicleColour).length % VEHICLE_COLOURS.length];
  }
  return vehicleColour[agent];
}

// ---------------------------------------------------------------------------------------- map
function mapBounds(scene) {
  // what matters (piles, wall, homes) with a margin, inside the arena; fixed for a run so
  // the static layer is drawn once
  const xs = [], ys = [];
  const add = (x, y) => { xs.push(x); ys.push(y); };
  for (const s of scene.wall.slots) add(s.centre[0], s.centre[1]);
  for (const p of scene.piles) for (const b of p.bricks) add(b[0], b[1]);
  for (const a of Object.values(scene.agents || {})) if (a.home) add(a.home[0], a.home[1]);
  const a = scene.arena;
  if (!xs.length) return a ? [a.x_min, a.y_min, a.x_max, a.y_max] : [-10, -10, 10, 10];
  const m = 4;
  let b = [Math.min(...xs) - m, Math.min(...ys) - m, Math.max(...xs) + m, Math.max(...ys) + m];
  if (a) b = [Math.max(b[0], a.x_min), Math.max(b[1], a.y_min), Math.min(b[2], a.x_max), Math.min(b[3], a.y_max)];
  return b;
}

function rotRect(cx, cy, len, wid, deg, attrs) {
  // a rectangle centred at (cx, cy) in map coordinates (y already flipped), rotated by deg (ENU)
  return `<rect x="${cx - len / 2}" y="${cy - wid / 2}" width="${len}" height="${wid}" ` +
    `transform="rotate(${-deg} ${cx} ${cy})" ${attrs}/>`;
}

let mapScene = null, mapK = 0.05;

function drawMapStatic(svg, scene) {
  const [x0, y0, x1, y1] = mapBounds(scene);
  const pad = 1;
  svg.setAttribute("viewBox", `${x0 - pad} ${-y1 - pad} ${x1 - x0 + 2 * pad} ${y1 - y0 + 2 * pad}`);
  const k = mapK = Math.max((x1 - x0 + 2 * pad) / (svg.clientWidth || 600),
    (y1 - y0 + 2 * pad) / (svg.clientHeight || 420));        // metres per screen pixel
  let out = '<g class="grid">';
  const step = (x1 - x0) > 60 ? 10 : 5;
  for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step) out += `<line x1="${x}" y1="${-y1}" x2="${x}" y2="${-y0}"/>`;
  for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step) out += `<line x1="${x0}" y1="${-y}" x2="${x1}" y2="${-y}"/>`;
  out += "</g>";
  if (scene.arena) {
    const g = scene.arena;
    out += `<rect class="arena" x="${g.x_min}" y="${-g.y_max}" width="${g.x_max - g.x_min}" height="${g.y_max - g.y_min}"><title>geofence</title></rect>`;
  }
  for (const p of scene.piles) {
    if (!p.bricks.length) continue;                // a pile this wall needs nothing from
    for (const b of p.bricks) out += rotRect(b[0], -b[1], p.width, p.length, p.heading_deg,
      `fill="${COLOURS[p.colour] || "#999"}" fill-opacity=".55" stroke="#333" stroke-width="${0.3 * k}"`);
    out += `<text class="pile-label" x="${p.x}" y="${-p.y + 1.4}" font-size="${12 * k}" text-anchor="middle">${esc(p.colour)} pile</text>`;
  }
  const slots = scene.wall.slots;
  if (scene.wall.origin) {
    const h = scene.wall.heading_deg * Math.PI / 180, o = scene.wall.origin, L = scene.wall.length;
    out += `<line class="wall-line" x1="${o[0]}" y1="${-o[1]}" x2="${o[0] + L * Math.cos(h)}" y2="${-(o[1] + L * Math.sin(h))}"/>`;
  }
  if (slots.length) {
    const s0 = slots[0];
    out += `<text class="map-label" x="${s0.centre[0]}" y="${-s0.centre[1] + 1.2}" font-size="${12 * k}">wall</text>`;
  }
  svg.innerHTML = out + '<g id="map-dyn"></g>';
}

function drawMap(st) {
  const svg = $("map"), scene = st.scene;
  if (mapScene !== scene.mission || !$("map-dyn")) { drawMapStatic(svg, scene); mapScene = scene.mission; }
  const k = mapK;
  const states = {};
  for (const s of st.slots) states[s.id] = s.state;
  let out = "";
  for (const s of scene.wall.slots) {
    const state = states[s.id] || "planned";
    out += rotRect(s.centre[0], -s.centre[1], s.length, s.width, s.yaw_deg,
      `class="slot map-slot ${state}" fill="${COLOURS[s.colour] || "#999"}" data-slot="${esc(s.id)}"`);
  }
  for (const v of st.vehicles) {
    const c = colourOf(v.id);
    if (v.track.length > 1) {
      out += `<polyline class="track" stroke="${c}" points="${v.track.map((p) => `${p[0]},${-p[1]}`).join(" ")}"/>`;
    }
  }
  for (const v of st.vehicles) {
    if (!v.pos) continue;
    const c = colourOf(v.id), [x, y] = [v.pos[0], -v.pos[1]], r = 9 * k;
    const yaw = v.yaw_deg ?? 0;
    const shape = v.type === "ugv"
      ? `<rect class="vehicle-shape" x="${-r}" y="${-r * 0.7}" width="${2 * r}" height="${1.4 * r}" fill="${c}"/>` +
        `<line x1="0" y1="0" x2="${1.6 * r}" y2="0" stroke="#111" stroke-width="${2 * k}"/>`
      : `<polygon class="vehicle-shape" points="${1.4 * r},0 ${-r},${0.9 * r} ${-0.5 * r},0 ${-r},${-0.9 * r}" fill="${c}"/>`;
    const carry = v.carrying ? `<circle r="${3.5 * k}" cx="0" cy="0" fill="#fff" stroke="#111" stroke-width="${k}"/>` : "";
    const lost = v.link_ok ? "" : `<circle r="${1.8 * r}" fill="none" stroke="#c62828" stroke-width="${2.5 * k}"/>`;
    out += `<g class="vehicle" data-agent="${esc(v.id)}" transform="translate(${x} ${y})">` +
      `<g transform="rotate(${-yaw})">${shape}</g>${carry}${lost}` +
      `<text class="map-label" x="${1.6 * r}" y="${-1.2 * r}" font-size="${12 * k}">${esc(v.id)}${v.carrying ? " · " + esc(v.carrying) : ""}</text>` +
      `<title>${esc(v.id)} ${esc(v.mode)} z=${fmt(v.pos[2])} m</title></g>`;
  }
  $("map-dyn").innerHTML = out;
}

// --------------------------------------------------------------------------------------- wall
function drawWall(st) {
  const svg = $("wall"), slots = st.scene.wall.slots;
  const states = {};
  for (const s of st.slots) states[s.id] = s;
  const L = Math.max(0.5, st.scene.wall.length);
  const H = Math.max(0.2, ...slots.map((s) => (s.layer + 1) * s.height));
  const pad = 0.05;
  svg.setAttribute("viewBox", `${-pad} ${-H - pad} ${L + 2 * pad} ${H + 2 * pad}`);
  svg.setAttribute("preserveAspectRatio", "xMidYMid meet");
  let out = `<line x1="${-pad}" y1="0" x2="${L + pad}" y2="0" stroke="#555" stroke-width="0.01"/>`;
  for (const s of slots) {
    const info = states[s.id] || { state: "planned", why: "" };
    const y = -(s.layer + 1) * s.height, w = s.along[1] - s.along[0];
    out += `<g class="wall-slot"><rect class="slot ${info.state}" data-slot="${esc(s.id)}" data-state="${info.state}" ` +
      `x="${s.along[0]}" y="${y}" width="${w}" height="${s.height}" fill="${COLOURS[s.colour] || "#999"}">` +
      `<title>${esc(s.id)} ${esc(s.colour)}: ${info.state.replace("_", " ")}${info.why ? " — " + esc(info.why) : ""}</title></rect>` +
      `<text class="slot-label" x="${s.along[0] + w / 2}" y="${y + s.height / 2}" font-size="${Math.min(0.07, w / 4)}">${esc(s.id)}</text></g>`;
  }
  svg.innerHTML = out;
  const c = st.slot_counts;
  $("slot-counts").innerHTML = `<small>placed <b id="placed-count">${c.placed}</b>/${slots.length}` +
    (c.in_progress ? `, in progress ${c.in_progress}` : "") + (c.missing ? `, <span class="link-lost">missing ${c.missing}</span>` : "") + "</small>";
}

// -------------------------------------------------------------------------------------- gantt
function niceStep(span) {
  const raw = span / 8, p = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [1, 2, 5, 10]) if (raw <= m * p) return m * p;
  return 10 * p;
}

let ganttKey = "";

function drawGantt(st) {
  const svg = $("gantt");
  const width = Math.max(600, svg.clientWidth || 900);
  const agents = [];
  for (const p of st.plans) for (const b of p.bars) if (!agents.includes(b.agent)) agents.push(b.agent);
  for (const v of st.vehicles) if (!agents.includes(v.id)) agents.push(v.id);
  const lanes = st.plans.length + 1, lane = 14, rowH = lanes * lane + 10, left = 60, top = 18;
  let planEnd = 0;
  for (const p of st.plans) for (const b of p.bars) planEnd = Math.max(planEnd, b.end);
  let tMax = Math.max(st.t, planEnd);
  for (const e of st.executed) tMax = Math.max(tMax, e.end ?? st.t);
  // the time axis grows in steps of 10 % so the static layer is redrawn rarely
  tMax = Math.max(10, planEnd * 1.02, Math.ceil(tMax / (planEnd * 0.1 || 10)) * (planEnd * 0.1 || 10));
  const xs = (t) => left + (t / tMax) * (width - left - 10);
  const height = top + agents.length * rowH + 6;
  const key = [width, tMax, st.plans.length, agents.join(",")].join("|");
  if (key !== ganttKey || !$("gantt-dyn")) {
    ganttKey = key;
    svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
    svg.style.height = height + "px";
    let out = '<g class="axis">';
    const step = niceStep(tMax);
    for (let t = 0; t <= tMax; t += step) {
      out += `<line x1="${xs(t)}" y1="${top - 4}" x2="${xs(t)}" y2="${height}"/><text x="${xs(t) + 2}" y="${top - 6}">${t.toFixed(0)} s</text>`;
    }
    out += "</g>";
    agents.forEach((agent, i) => {
      const y0 = top + i * rowH;
      out += `<text class="row-label" x="4" y="${y0 + rowH / 2}">${esc(agent)}</text>`;
      st.plans.forEach((p, k) => {
        const y = y0 + k * lane, old = k < st.plans.length - 1 ? " old" : "";
        if (st.plans.length > 1) out += `<text class="lane-label" x="${left - 22}" y="${y + 10}">v${p.version}</text>`;
        for (const b of p.bars) if (b.agent === agent) {
          out += `<rect class="bar plan ${b.action}${old}" data-id="${esc(b.id)}" x="${xs(b.start)}" y="${y + 1}" ` +
            `width="${Math.max(1, xs(b.end) - xs(b.start))}" height="${lane - 2}"><title>planned ${esc(b.id)}: ${fmt(b.start)}–${fmt(b.end)} s</title></rect>`;
        }
      });
      out += `<text class="lane-label" x="${left - 22}" y="${y0 + st.plans.length * lane + 10}">exec</text>`;
      out += `<line x1="${left}" y1="${y0 + rowH - 4}" x2="${width}" y2="${y0 + rowH - 4}" stroke="#eee"/>`;
    });
    svg.innerHTML = out + '<g id="gantt-dyn"></g>';
  }
  let out = "";
  agents.forEach((agent, i) => {
    const ye = top + i * rowH + st.plans.length * lane;
    for (const e of st.executed) if (e.agent === agent) {
      const end = e.end ?? st.t, running = e.end === null || e.end === undefined;
      out += `<rect class="bar exec ${e.action} ${running ? "running" : ""} ${e.status === "failed" ? "failed" : ""}" ` +
        `data-id="${esc(e.id)}" x="${xs(e.start)}" y="${ye + 1}" width="${Math.max(1, xs(end) - xs(e.start))}" height="${lane - 2}">` +
        `<title>executed ${esc(e.id)}: ${fmt(e.start)}–${running ? "…" : fmt(e.end)} s (${esc(e.status)})</title></rect>`;
    }
  });
  out += `<line class="now-line" x1="${xs(st.t)}" y1="${top - 4}" x2="${xs(st.t)}" y2="${height}"><title>now: ${fmt(st.t)} s</title></line>`;
  $("gantt-dyn").innerHTML = out;
}

// ---------------------------------------------------------------------------- vehicles, events
function drawVehicles(st) {
  const rows = st.vehicles.map((v) => {
    const batt = v.battery_pct === null ? "–" : `${fmt(v.battery_pct, 0)} %`;
    const link = v.link_ok ? '<span class="link-ok">ok</span>' : '<span class="link-lost">LOST</span>';
    const doing = [v.doing, v.waiting ? `waiting ${v.waiting}` : "", v.failed ? `FAILED: ${v.failed}` : ""]
      .filter(Boolean).map(esc).join("<br>") || '<span class="muted">idle</span>';
    const pos = v.pos ? `${fmt(v.pos[0])}, ${fmt(v.pos[1])}, ${fmt(v.pos[2])}` : "–";
    const mode = esc(v.mode || "–") + (v.armed ? " · armed" : "") + (v.landed ? ` · ${esc(v.landed)}` : "");
    return `<tr class="vehicle" data-agent="${esc(v.id)}"><td><span class="swatch" style="background:${colourOf(v.id)}"></span>` +
      `<b>${esc(v.id)}</b> <span class="muted">${esc(v.type)}</span></td><td>${mode}</td><td>${batt}</td><td>${link}</td>` +
      `<td>${esc(v.carrying) || "–"}</td><td class="doing">${doing}</td><td>${pos}</td></tr>`;
  });
  document.querySelector("#vehicles tbody").innerHTML = rows.join("");
}

let eventsKey = "";

function drawEvents(st) {
  const lastEvent = st.events[st.events.length - 1];
  const key = st.events.length + "|" + (lastEvent ? lastEvent.t + lastEvent.event : "");
  if (key === eventsKey) return;
  eventsKey = key;
  const items = st.events.slice(-200).reverse().map((e) =>
    `<li class="${esc(e.event)}"><span class="t">${fmt(e.t)} s</span> <b>${esc(e.agent || "run")}</b> ` +
    `${esc(e.event.replace("_", " "))} ${esc(e.action)} ${esc(e.detail)}</li>`);
  $("events").innerHTML = items.join("") || '<li class="muted">none yet</li>';
}

function drawSummary(st) {
  const v = $("verdict"), box = $("summary");
  if (!st.ended || !st.verdict) {
    v.hidden = true;
    box.innerHTML = '<p class="muted">shown when the run ends</p>';
    return;
  }
  v.hidden = false;
  v.className = "verdict " + (st.verdict.ok ? "ok" : "bad");
  v.textContent = st.verdict.text;
  const s = st.summary || {}, lines = [];
  lines.push(`<p class="verdict-line ${st.verdict.ok ? "ok" : "bad"}" id="summary-verdict">${esc(st.verdict.text)}</p>`);
  if (s.planned_makespan_s !== undefined) {
    lines.push(`<p>makespan: executed ${s.executed_makespan_s == null ? "incomplete" : fmt(s.executed_makespan_s) + " s"} against ${fmt(s.planned_makespan_s)} s planned` +
      (s.executed_makespan_ratio ? ` (ratio ${fmt(s.executed_makespan_ratio, 3)})` : "") + "</p>");
    lines.push(`<p>bricks placed: <b id="summary-placed">${(s.bricks_placed || []).length}</b>/${s.bricks_planned}</p>`);
  }
  const w = s.wall;
  if (w && w.slots) {
    const errs = w.slots.filter((x) => x.error_m !== null).map((x) => x.error_m);
    lines.push(`<p>wall report: ${w.ok ? "OK" : "NOT RIGHT"}; placed <b id="world-placed">${w.slots.filter((x) => x.placed).length}</b>/${w.slots.length}` +
      (errs.length ? `, max slot error ${fmt(100 * Math.max(...errs))} cm` : "") +
      `, missing ${esc((w.missing || []).join(", ") || "none")}, dropped ${esc((w.dropped || []).join(", ") || "none")}` +
      (w.min_separation_m != null ? `, min separation ${fmt(w.min_separation_m, 2)} m` : "") + "</p>");
  }
  if (s.failure) lines.push(`<p class="link-lost">failure: ${esc(s.failure)}</p>`);
  for (const line of s.safe_state || []) lines.push(`<p>safe state: ${esc(line)}</p>`);
  const tl = s.tick_lateness;
  if (tl && tl.count) {
    lines.push(`<p class="muted">setpoint ticks: ${tl.count}, late by median ${fmt(tl.median_wall_ms, 2)} ms, p99 ${fmt(tl.p99_wall_ms, 2)} ms, max ${fmt(tl.max_wall_ms, 1)} ms (wall)</p>`);
  }
  box.innerHTML = lines.join("");
}

function drawHeader(st) {
  $("mission").textContent = st.scene.mission || "mortar";
  $("mode").textContent = st.mode === "replay" ? "replay" : (st.ended ? "run ended" : "live");
  $("plan-time").textContent = `${fmt(st.t)} s`;
  const pace = $("pace"), d = st.last_delay_s;
  if (d === null || d === undefined) { pace.textContent = ""; pace.className = "badge"; }
  else {
    pace.textContent = d > 0 ? `${fmt(d)} s behind plan` : `${fmt(-d)} s ahead of plan`;
    pace.className = "badge " + (d > 0 ? "behind" : "ahead");
    pace.title = "the latest finished action's end against its planned end";
  }
}

let pending = null;

function render(st) {
  // draw at most once per frame, the latest state only
  if (pending === null) requestAnimationFrame(() => { const s = pending; pending = null; draw(s); });
  pending = st;
}

function draw(st) {
  last = st;
  drawHeader(st);
  drawMap(st);
  drawWall(st);
  drawGantt(st);
  drawVehicles(st);
  drawEvents(st);
  drawSummary(st);
  document.body.dataset.updates = String(Number(document.body.dataset.updates || 0) + 1);
}

// ------------------------------------------------------------------------------ live / replay
function live() {
  const status = $("link-status");
  const es = new EventSource("events");
  es.onmessage = (ev) => { status.textContent = ""; status.className = "badge"; render(JSON.parse(ev.data)); };
  es.onerror = () => {
    if (last && last.ended) { es.close(); status.textContent = "server gone (run ended)"; }
    else { status.textContent = "reconnecting…"; }
    status.className = "badge lost";
  };
}

function replay(meta) {
  $("replay").hidden = false;
  const slider = $("slider"), label = $("slider-time"), play = $("play");
  const tEnd = Math.ceil(meta.t_end * 10) / 10;     // the slider's end shows the end of the run
  meta.t_end = tEnd;
  slider.max = tEnd;
  slider.value = tEnd;
  let busy = false, wanted = null, timer = null;
  const fetchAt = (t) => {
    wanted = t;
    if (busy) return;
    busy = true;
    const asked = wanted;
    fetch(`state?t=${asked}`).then((r) => r.json()).then((st) => {
      render(st);
      busy = false;
      if (wanted !== asked) fetchAt(wanted);
    }).catch(() => { busy = false; });
  };
  const show = () => { label.textContent = `${Number(slider.value).toFixed(1)} s`; fetchAt(Number(slider.value)); };
  slider.addEventListener("input", show);
  play.addEventListener("click", () => {
    if (timer) { clearInterval(timer); timer = null; play.textContent = "▶ play"; return; }
    if (Number(slider.value) >= meta.t_end) slider.value = 0;
    play.textContent = "❚❚ pause";
    timer = setInterval(() => {
      const v = Math.min(meta.t_end, Number(slider.value) + Number($("speed").value) * 0.2);
      slider.value = v;
      show();
      if (v >= meta.t_end) { clearInterval(timer); timer = null; play.textContent = "▶ play"; }
    }, 200);
  });
  show();
}

window.addEventListener("resize", () => { if (last) { mapScene = null; ganttKey = ""; draw(last); } });
fetch("meta").then((r) => r.json()).then((meta) => {
  if (meta.mode === "replay") replay(meta); else live();
}).catch(() => { $("link-status").textContent = "no server"; });
