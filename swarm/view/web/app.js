// swarm view: the page. Plain JS and a 2D canvas; everything comes from this page's server
// as Server-Sent Events on /events (see swarm/view/model.py for what each message holds).
"use strict";
(() => {
  const $ = (id) => document.getElementById(id);
  const TAU = Math.PI * 2;
  const S = {
    mode: null, consts: null, world: null, formation: null,
    leaderOf: new Map(), leads: new Set(),
    prev: null, cur: null, trails: new Map(), err: { t: [], e: [] }, marks: [],
    status: null, statusRecv: 0, lastFrame: 0, everFrame: false, framesIn: 0,
    selected: null,
    view: { cx: 0, cy: 0, scale: 40, follow: true, ready: false, goal: null },
    sseOpen: false, sseDownSince: performance.now(), rows: new Map(), replay: null,
    show: { rays: true, slots: true, links: true, trails: true, labels: true },
  };
  window.__view = S;
  window.__fps = 0;

  // ---------------------------------------------------------------- messages from the server
  function onHello(h) {
    S.consts = h;
    S.mode = h.mode;
    $("source").textContent = h.mode === "live" ? `live · ${h.source}` : `recording · ${h.source}`;
    document.title = `swarm view · ${h.source}`;
    $("commands").hidden = h.mode !== "live";
    $("transport").hidden = h.mode !== "replay";
    $("stage").classList.toggle("replay", h.mode === "replay");
    fillPresets(h.presets || []);
    if (h.mode === "replay" && h.replay) setupTransport(h.replay);
    onWorld(h.world);
    onFormation(h.formation);
    S.prev = S.cur = null;
    onSnapshot(h);
    if (h.frame) onFrame(h.frame);
    pill();
  }

  function onWorld(w) { S.world = w; }

  function onFormation(f) {
    const old = S.formation;
    S.formation = f;
    S.leaderOf.clear(); S.leads.clear();
    if (!f) return;
    f.teams.forEach((team) => {
      S.leads.add(team.lead);
      for (const [id, row] of Object.entries(team.rows)) {
        if (row[0]) S.leaderOf.set(+id, row[0]);
      }
    });
    if (old && old.version !== f.version) flash("version");
    updatePanel();
  }

  function onSnapshot(h) {
    S.trails.clear();
    for (const [id, pts] of Object.entries(h.trails || {})) S.trails.set(+id, pts.slice());
    S.err = { t: (h.errors && h.errors.t) || [], e: (h.errors && h.errors.e) || [] };
    S.marks = [];
    const log = $("log");
    log.textContent = "";
    for (const line of h.log || []) addLog(line);
    S.prev = null;
  }

  function parseFrame(f) {
    const r = f.r, n = r.length / 4;
    const ids = new Array(n), pos = new Float64Array(n * 3), index = new Map();
    for (let k = 0; k < n; k++) {
      ids[k] = r[4 * k];
      pos[3 * k] = r[4 * k + 1]; pos[3 * k + 1] = r[4 * k + 2]; pos[3 * k + 2] = r[4 * k + 3];
      index.set(ids[k], k);
    }
    const slots = new Map();
    for (let k = 0; k < f.sl.length; k += 3) slots.set(f.sl[k], [f.sl[k + 1], f.sl[k + 2]]);
    return { recv: performance.now(), t: f.t, tick: f.tick, ids, pos, index, ir: f.ir, ob: f.ob, slots, e: f.e };
  }

  function onFrame(f) {
    const fr = parseFrame(f);
    const c = S.cur;
    S.prev = c && fr.t >= c.t && fr.t - c.t < 1.0 ? c : null;
    S.cur = fr;
    S.lastFrame = fr.recv;
    S.everFrame = true;
    S.framesIn++;
    if (f.tr) {
      const keep = 2 * ((S.consts && S.consts.trail_points) || 48);
      for (let k = 0; k < f.tr.length; k += 3) {
        let pts = S.trails.get(f.tr[k]);
        if (!pts) S.trails.set(f.tr[k], pts = []);
        pts.push(f.tr[k + 1], f.tr[k + 2]);
        if (pts.length > keep) pts.splice(0, pts.length - keep);
      }
    }
    const E = S.err, period = (S.consts && S.consts.error_period) || 0.1;
    const last = E.t.length ? E.t[E.t.length - 1] : -Infinity;
    if (fr.t < last - 1.0) { E.t = []; E.e = []; }
    if (!E.t.length || fr.t >= last + period - 1e-9) {
      E.t.push(fr.t); E.e.push(fr.e);
      const keep = (S.consts && S.consts.error_points) || 900;
      if (E.t.length > keep) { E.t.splice(0, E.t.length - keep); E.e.splice(0, E.e.length - keep); }
    }
    chartDirty = true;
  }

  function onStatus(st) {
    S.status = st;
    S.statusRecv = performance.now();
    if (st.replay) updateTransport(st.replay);
    updatePanel();
    pill();
  }

  function addLog(line) {
    const li = document.createElement("li");
    li.className = line.kind;
    const t = document.createElement("span");
    t.className = "lt";
    t.textContent = `${line.t.toFixed(1)} s`;
    li.append(t, document.createTextNode(line.text));
    const log = $("log");
    log.prepend(li);
    while (log.childElementCount > 200) log.lastElementChild.remove();
    if (line.kind === "formation") { S.marks.push(line.t); chartDirty = true; }
  }

  // ---------------------------------------------------------------- the connection
  let es = null;
  function connect() {
    es = new EventSource("events");
    es.onopen = () => { S.sseOpen = true; pill(); };
    es.onerror = () => {
      if (S.sseOpen) { S.sseOpen = false; S.sseDownSince = performance.now(); }
      pill();
      if (es.readyState === EventSource.CLOSED) setTimeout(connect, 2000);
    };
    const on = (kind, fn) => es.addEventListener(kind, (e) => {
      try { fn(JSON.parse(e.data)); } catch (err) { console.error(kind, err); }
    });
    on("hello", onHello);
    on("world", onWorld);
    on("formation", onFormation);
    on("frame", onFrame);
    on("status", onStatus);
    on("log", addLog);
    on("snapshot", onSnapshot);
  }

  // seconds since the swarm last sent truth: the server's count (a browser that connects to
  // a view of a stopped swarm must not take its last frame for news), else our own
  function dataAge() {
    const now = performance.now(), st = S.status;
    if (st && st.age !== null && st.age !== undefined) return st.age + (now - S.statusRecv) / 1000;
    return S.everFrame ? (now - S.lastFrame) / 1000 : Infinity;
  }

  function pill() {
    const p = $("conn");
    if (!S.sseOpen) { p.textContent = "view server lost"; p.className = "pill down"; return; }
    if (S.mode === "replay") {
      const r = S.status && S.status.replay;
      p.textContent = r && !r.loaded ? "replay · loading" : "replay";
      p.className = "pill replay";
    } else if (S.mode === "live") {
      const stale = !S.everFrame || dataAge() > 2;
      p.textContent = stale ? "live · no data" : "live";
      p.className = stale ? "pill down" : "pill live";
    }
  }

  function banner() {
    const b = $("banner"), now = performance.now(), st = S.status;
    let text = null, cls = "banner";
    if (!S.sseOpen) {
      const down = (now - S.sseDownSince) / 1000;
      if (down > 1) { text = `lost the view server ${Math.floor(down)} s ago: retrying`; cls += " bad"; }
    } else if (S.mode === "live") {
      const note = st && st.note;
      if (!S.everFrame) { text = note || "waiting for data from the swarm..."; cls += " info"; }
      else {
        const age = dataAge();
        if (age > 2) text = `no data from the swarm for ${Math.floor(age)} s` + (note ? ` \u00b7 ${note}` : "");
        else if (note) { text = note; cls += " info"; }
      }
    } else if (S.mode === "replay" && st && st.note) { text = st.note; cls += " info"; }
    b.hidden = !text;
    if (text && b.textContent !== text) b.textContent = text;
    b.className = cls;
    pill();
  }
  setInterval(banner, 250);

  // ---------------------------------------------------------------- the panel
  function setText(el, text) { if (el.textContent !== text) el.textContent = text; }
  function flash(id) {
    const el = $(id);
    el.classList.add("flash");
    setTimeout(() => el.classList.remove("flash"), 2500);
  }
  const colour = (id) => { const p = (S.consts && S.consts.palette) || ["#58a6ff"]; return p[(id - 1) % p.length]; };
  const fmtErr = (e) => (e === null || e === undefined ? "-" : e.toFixed(3));

  function updatePanel() {
    const st = S.status, f = S.formation;
    setText($("tick"), st && st.tick !== null ? String(st.tick) : "-");
    setText($("simt"), st && st.t !== null ? `${st.t.toFixed(1)} s` : "-");
    setText($("rate"), st && st.rate !== null ? `${st.rate.toFixed(0)} /s` : "-");
    setText($("version"), f ? String(f.version) : "-");
    setText($("lead"), f ? f.teams.map((t) => `R${t.lead}`).join(", ") : "-");
    setText($("fname"), f ? f.teams.map((t) => t.name).join(", ") : "-");
    const e = S.cur ? S.cur.e : null;
    setText($("ferr"), e && e.length ? e.map((x) => (x === null ? "-" : `${x.toFixed(3)} m`)).join(", ") : "-");
    if (!st) return;
    const alive = st.robots.filter((r) => r[3] !== 0).length;
    setText($("alive"), `${alive} / ${st.robots.length}`);
    syncRows(st.robots);
  }

  function syncRows(robots) {
    const body = $("robots");
    const ids = robots.map((r) => r[0]).join(",");
    if (ids !== body.dataset.ids) {
      body.dataset.ids = ids;
      body.textContent = "";
      S.rows.clear();
      for (const r of robots) {
        const tr = document.createElement("tr");
        tr.dataset.id = r[0];
        tr.innerHTML = `<td class="rid"><span class="sw"></span><span class="name"></span><span class="star"></span></td>`
          + `<td class="mode"></td><td class="leader"></td><td class="num err"></td><td class="state"></td>`
          + `<td class="act"><button class="halt" data-op="stop">stop</button><button class="kill" data-op="kill">kill</button></td>`;
        tr.querySelector(".sw").style.background = colour(r[0]);
        tr.querySelector(".name").textContent = `R${r[0]}`;
        body.append(tr);
        S.rows.set(r[0], tr);
      }
    }
    const live = S.mode === "live";
    // only the rows in sight (and a few around) are touched: with 100 robots, re-laying out
    // the whole table four times a second costs frames
    const box = body.closest(".robots"), first = body.firstElementChild;
    const rh = (first && first.offsetHeight) || 22;
    const lo = Math.floor(box.scrollTop / rh) - 3, hi = Math.ceil((box.scrollTop + box.clientHeight) / rh) + 3;
    for (let k = Math.max(0, lo); k < Math.min(robots.length, hi); k++) {
      const [id, mode, leader, alive, err, halted] = robots[k];
      const tr = S.rows.get(id);
      const lead = S.leads.has(id);
      const leaderNow = S.leaderOf.get(id) || (lead ? 0 : leader);
      setText(tr.querySelector(".star"), lead ? "\u2605" : "");
      setText(tr.querySelector(".mode"), mode || "-");
      setText(tr.querySelector(".leader"), leaderNow ? `R${leaderNow}` : lead ? "lead" : "-");
      setText(tr.querySelector(".err"), fmtErr(err));
      const state = alive === 0 ? "lost" : halted ? "stopped" : alive === 1 ? "alive" : "-";
      const sc = tr.querySelector(".state");
      setText(sc, state);
      sc.className = `state st-${alive === 0 ? "dead" : halted ? "halted" : "alive"}`;
      tr.classList.toggle("dead", alive === 0);
      tr.classList.toggle("selected", S.selected === id);
      const halt = tr.querySelector(".halt"), kill = tr.querySelector(".kill");
      halt.hidden = kill.hidden = !live;
      halt.dataset.op = halted ? "resume" : "stop";
      setText(halt, halted ? "resume" : "stop");
      halt.disabled = alive === 0;
      kill.disabled = alive === 0 || tr.dataset.killing === "1";
    }
  }

  function fillPresets(list) {
    const sel = $("preset");
    if (sel.options.length) return;
    for (const p of list) {
      const o = document.createElement("option");
      o.value = p.name;
      o.textContent = p.n ? `${p.name} (${p.n})` : `${p.name} (sized by team)`;
      o.title = p.desc;
      sel.append(o);
    }
    sel.value = "wedge";
  }

  function fillTeams() {
    const sel = $("team"), n = S.formation ? S.formation.teams.length : 1;
    sel.hidden = n < 2;
    if (sel.options.length === n) return;
    sel.textContent = "";
    for (let k = 1; k <= n; k++) {
      const o = document.createElement("option");
      o.value = k; o.textContent = `team ${k}`;
      sel.append(o);
    }
  }
  setInterval(fillTeams, 1000);

  let toastTimer = null;
  function toast(text, bad) {
    const t = $("toast");
    t.textContent = text;
    t.className = bad ? "toast bad" : "toast";
    t.hidden = false;
    clearTimeout(toastTimer);
    toastTimer = setTimeout(() => { t.hidden = true; }, 3500);
  }

  async function post(path, req) {
    try {
      const r = await fetch(path, { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(req) });
      return await r.json();
    } catch (e) {
      return { ok: false, error: "the view server did not answer" };
    }
  }

  async function command(req) {
    const j = await post("api/control", req);
    toast(j.ok ? j.did || "done" : `refused: ${j.error}`, !j.ok);
    return j;
  }

  $("robots").addEventListener("click", async (ev) => {
    const tr = ev.target.closest("tr");
    if (!tr) return;
    const id = +tr.dataset.id;
    const btn = ev.target.closest("button");
    if (!btn) { select(S.selected === id ? null : id); return; }
    const op = btn.dataset.op;
    if (op === "kill") tr.dataset.killing = "1";
    btn.disabled = true;
    const j = await command({ op, id });
    if (!j.ok) { tr.dataset.killing = ""; btn.disabled = false; }
  });
  document.querySelector(".robots").addEventListener("scroll", updatePanel, { passive: true });
  $("set-formation").addEventListener("click", () => {
    command({ op: "formation", spec: $("preset").value, team: +($("team").value || 1) });
  });

  function select(id) {
    S.selected = id;
    for (const [rid, tr] of S.rows) tr.classList.toggle("selected", rid === id);
    if (id !== null && S.rows.has(id)) S.rows.get(id).scrollIntoView({ block: "nearest" });
  }

  // ---------------------------------------------------------------- replay transport
  let seeking = false, seekTimer = null;
  function setupTransport(r) {
    const sp = $("speed");
    if (!sp.options.length) {
      for (const s of r.speeds) {
        const o = document.createElement("option");
        o.value = s; o.textContent = `${s}\u00d7`;
        sp.append(o);
      }
    }
    updateTransport(r);
  }
  function updateTransport(r) {
    S.replay = r;
    const seek = $("seek");
    seek.min = r.t0; seek.max = Math.max(r.t1, r.t0 + 0.01);
    if (!seeking) seek.value = r.t;
    setText($("clock"), `${r.t.toFixed(1)} / ${r.t1.toFixed(1)} s`);
    setText($("play"), r.playing ? "\u275a\u275a" : "\u25b6");
    $("speed").value = String(r.speed);
  }
  const play = (req) => post("api/play", req).then((j) => { if (j.ok === false) toast(j.error, true); });
  $("play").addEventListener("click", () => play({ op: "toggle" }));
  $("speed").addEventListener("change", (e) => play({ op: "speed", speed: +e.target.value }));
  $("seek").addEventListener("input", (e) => {
    seeking = true;
    setText($("clock"), `${(+e.target.value).toFixed(1)} / ${S.replay ? S.replay.t1.toFixed(1) : "?"} s`);
    if (!seekTimer) seekTimer = setTimeout(() => { seekTimer = null; play({ op: "seek", t: +$("seek").value }); }, 120);
  });
  $("seek").addEventListener("change", (e) => { seeking = false; play({ op: "seek", t: +e.target.value }); });
  document.addEventListener("keydown", (e) => {
    if (S.mode !== "replay" || e.target.tagName === "SELECT" || e.target.tagName === "INPUT" && e.target.type !== "range") return;
    if (e.code === "Space") { e.preventDefault(); play({ op: "toggle" }); }
    else if (e.code === "ArrowLeft" || e.code === "ArrowRight") {
      e.preventDefault();
      const d = (e.shiftKey ? 1 : 5) * (e.code === "ArrowLeft" ? -1 : 1);
      play({ op: "seek", t: (S.replay ? S.replay.t : 0) + d });
    }
  });

  // ---------------------------------------------------------------- view toggles
  for (const k of Object.keys(S.show)) {
    $(`show-${k}`).addEventListener("change", (e) => { S.show[k] = e.target.checked; });
  }
  $("follow").addEventListener("click", () => setFollow(!S.view.follow));
  $("fit-all").addEventListener("click", () => { setFollow(false); S.view.goal = fitBox(true); });
  function setFollow(on) {
    S.view.follow = on;
    $("follow").classList.toggle("on", on);
    if (!on) S.view.goal = null;
  }

  // ---------------------------------------------------------------- drawing
  const cv = $("arena"), ctx = cv.getContext("2d", { alpha: false });
  let W = 0, H = 0, dpr = 1;
  let X = new Float64Array(0), Y = new Float64Array(0), P = new Float64Array(0);

  function resize() {
    dpr = window.devicePixelRatio || 1;
    const w = Math.round(cv.clientWidth * dpr), h = Math.round(cv.clientHeight * dpr);
    if (w !== cv.width || h !== cv.height) { cv.width = w; cv.height = h; }
    W = cv.width / dpr; H = cv.height / dpr;
  }

  function avail() {  // the part of the canvas not under the toolbar and the chart (CSS px)
    const bottom = S.mode === "replay" ? 186 : 140;
    return { x: 0, y: 46, w: W, h: Math.max(60, H - 46 - bottom) };
  }

  function interpolate(now) {
    const c = S.cur, p = S.prev, n = c.ids.length;
    if (X.length < n) { X = new Float64Array(n); Y = new Float64Array(n); P = new Float64Array(n); }
    let a = 1;
    if (p) { const span = c.recv - p.recv; a = span > 1 ? Math.min(1, (now - c.recv) / span) : 1; }
    for (let k = 0; k < n; k++) {
      const x1 = c.pos[3 * k], y1 = c.pos[3 * k + 1], f1 = c.pos[3 * k + 2];
      const j = a < 1 ? p.index.get(c.ids[k]) : undefined;
      if (j === undefined) { X[k] = x1; Y[k] = y1; P[k] = f1; continue; }
      const x0 = p.pos[3 * j], y0 = p.pos[3 * j + 1], f0 = p.pos[3 * j + 2];
      let df = f1 - f0;
      df -= TAU * Math.round(df / TAU);
      X[k] = x0 + (x1 - x0) * a; Y[k] = y0 + (y1 - y0) * a; P[k] = f0 + df * a;
    }
    return a;
  }

  function lerpPair(p, c, key, a) {  // a slot or an obstacle centre, interpolated when it can be
    if (!p || a >= 1) return c;
    const q = key === undefined ? null : p.slots.get(key);
    if (!q) return c;
    return [q[0] + (c[0] - q[0]) * a, q[1] + (c[1] - q[1]) * a];
  }

  function diameter() { return (S.world && S.world.diameter) || 0.3; }

  function fitBox(all) {
    const c = S.cur;
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    const add = (x, y, m) => { x0 = Math.min(x0, x - m); x1 = Math.max(x1, x + m); y0 = Math.min(y0, y - m); y1 = Math.max(y1, y + m); };
    if (c) {
      for (let k = 0; k < c.ids.length; k++) add(c.pos[3 * k], c.pos[3 * k + 1], 0);
      if (S.show.slots) for (const [, s] of c.slots) add(s[0], s[1], 0);
    }
    if (all) {
      for (const pts of S.trails.values()) for (let k = 0; k < pts.length; k += 2) add(pts[k], pts[k + 1], 0);
      if (S.world) S.world.obstacles.forEach((o, i) => {
        const ob = c && c.ob.length > 2 * i ? [c.ob[2 * i], c.ob[2 * i + 1]] : o.center;
        add(ob[0], ob[1], 0.5);
      });
      if (S.formation) for (const t of S.formation.teams) if (t.target) add(t.target[0], t.target[1], 0.5);
    }
    if (x0 === Infinity) { x0 = -3; x1 = 3; y0 = -3; y1 = 3; }
    const m = Math.max(3 * diameter(), 0.05 * Math.max(x1 - x0, y1 - y0));
    x0 -= m; x1 += m; y0 -= m; y1 += m;
    const minSpan = 20 * diameter();  // 6 m for a 30 cm robot, 1.1 m for a Khepera
    const A = avail();
    const scale = Math.min(A.w / Math.max(x1 - x0, minSpan), A.h / Math.max(y1 - y0, minSpan));
    return { cx: (x0 + x1) / 2, cy: (y0 + y1) / 2, scale };
  }

  let lastDraw = performance.now();
  function updateView(now) {
    const v = S.view, dt = Math.min(0.2, (now - lastDraw) / 1000);
    if (v.follow && S.cur) v.goal = fitBox(false);
    if (!v.goal) return;
    if (!v.ready) { Object.assign(v, v.goal); v.ready = true; return; }
    // zoom out at once when the swarm spreads, zoom in slowly: no pumping
    const g = v.goal, k = 1 - Math.exp(-dt / 0.5);
    v.cx += (g.cx - v.cx) * k; v.cy += (g.cy - v.cy) * k;
    v.scale = g.scale < v.scale ? v.scale + (g.scale - v.scale) * Math.min(1, 3 * k) : v.scale + (g.scale - v.scale) * k * 0.5;
  }

  // world (m) <-> screen (CSS px)
  function toScreen(x, y) { const A = avail(), v = S.view; return [A.x + A.w / 2 + (x - v.cx) * v.scale, A.y + A.h / 2 - (y - v.cy) * v.scale]; }
  function toWorld(sx, sy) { const A = avail(), v = S.view; return [v.cx + (sx - A.x - A.w / 2) / v.scale, v.cy - (sy - A.y - A.h / 2) / v.scale]; }
  function worldTransform() {
    const A = avail(), v = S.view, k = v.scale * dpr;
    ctx.setTransform(k, 0, 0, -k, (A.x + A.w / 2) * dpr - v.cx * k, (A.y + A.h / 2) * dpr + v.cy * k);
  }
  const px = (n) => n / S.view.scale;  // a width of n CSS px, in metres

  function niceStep(minM) {
    for (const s of [0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500]) if (s >= minM) return s;
    return 1000;
  }

  function drawGrid() {
    const [wx0, wy1] = toWorld(0, 0), [wx1, wy0] = toWorld(W, H);
    const step = niceStep(45 / S.view.scale);
    const every = Math.abs(step / Math.pow(10, Math.floor(Math.log10(step) + 1e-9)) - 5) < 1e-6 ? 2 : 5;
    ctx.lineWidth = px(1);
    for (const major of [false, true]) {
      ctx.beginPath();
      const st = major ? step * every : step;
      for (let x = Math.ceil(wx0 / st) * st; x <= wx1; x += st) { ctx.moveTo(x, wy0); ctx.lineTo(x, wy1); }
      for (let y = Math.ceil(wy0 / st) * st; y <= wy1; y += st) { ctx.moveTo(wx0, y); ctx.lineTo(wx1, y); }
      ctx.strokeStyle = major ? "rgba(140,170,210,0.11)" : "rgba(140,170,210,0.045)";
      ctx.stroke();
    }
    return step;
  }

  // Level of detail: rasterising strokes is most of the page's cost (software canvas), so a
  // big swarm gets fewer trail vertices, and details too small to see are not drawn.
  const MAX_TRAIL_VERTICES = 1500;

  function drawTrails() {
    const pal = S.consts.palette, c = S.cur;
    let total = 0;
    for (const pts of S.trails.values()) total += pts.length / 2;
    const step = 2 * Math.max(1, Math.ceil(total / MAX_TRAIL_VERTICES));
    ctx.lineWidth = px(1.6);
    ctx.lineJoin = "round";
    for (let ci = 0; ci < pal.length; ci++) {
      ctx.beginPath();
      let any = false;
      for (const [id, pts] of S.trails) {
        if ((id - 1) % pal.length !== ci || pts.length < 2) continue;
        const n = pts.length;
        ctx.moveTo(pts[(n - 2) % step], pts[(n - 2) % step + 1]);  // keep the newest point
        for (let k = (n - 2) % step + step; k < n; k += step) ctx.lineTo(pts[k], pts[k + 1]);
        const j = c.index.get(id);
        if (j !== undefined) ctx.lineTo(X[j], Y[j]);
        any = true;
      }
      if (!any) continue;
      ctx.strokeStyle = pal[ci];
      ctx.globalAlpha = 0.42;
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
  }

  function drawObstacles(a) {
    if (!S.world) return;
    const c = S.cur, p = S.prev;
    ctx.fillStyle = "#34527a";
    ctx.strokeStyle = "#6f98cc";
    ctx.lineWidth = px(1.2);
    S.world.obstacles.forEach((o, i) => {
      let cx = o.center[0], cy = o.center[1];
      if (c.ob.length > 2 * i + 1) {
        cx = c.ob[2 * i]; cy = c.ob[2 * i + 1];
        if (p && a < 1 && p.ob.length > 2 * i + 1) { cx = p.ob[2 * i] + (cx - p.ob[2 * i]) * a; cy = p.ob[2 * i + 1] + (cy - p.ob[2 * i + 1]) * a; }
      }
      const dx = cx - o.center[0], dy = cy - o.center[1];
      ctx.beginPath();
      if (o.kind === "circle") ctx.arc(cx, cy, o.radius, 0, TAU);
      else if (o.kind === "rect") {
        const ca = Math.cos(o.angle || 0), sa = Math.sin(o.angle || 0), hw = o.size[0] / 2, hh = o.size[1] / 2;
        [[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]].forEach(([u, w], k) => {
          const x = cx + u * ca - w * sa, y = cy + u * sa + w * ca;
          if (k) ctx.lineTo(x, y); else ctx.moveTo(x, y);
        });
        ctx.closePath();
      } else {
        o.points.forEach(([x, y], k) => (k ? ctx.lineTo(x + dx, y + dy) : ctx.moveTo(x + dx, y + dy)));
        ctx.closePath();
      }
      ctx.fill();
      ctx.stroke();
    });
  }

  function drawTargets() {
    if (!S.formation) return;
    ctx.strokeStyle = "#f0605d";
    ctx.lineWidth = px(2);
    for (const t of S.formation.teams) {
      if (!t.target) continue;
      const [x, y] = t.target, r = Math.max(0.25, px(9));
      ctx.beginPath();
      ctx.arc(x, y, r, 0, TAU);
      ctx.moveTo(x - 1.6 * r, y); ctx.lineTo(x + 1.6 * r, y);
      ctx.moveTo(x, y - 1.6 * r); ctx.lineTo(x, y + 1.6 * r);
      ctx.stroke();
    }
  }

  function drawSlots(a) {
    const c = S.cur, p = S.prev, pal = S.consts.palette, r = Math.max(diameter() / 2, px(3));
    const big = diameter() / 2 * S.view.scale >= 5;  // dashed rings; else faint discs
    ctx.lineWidth = px(1.3);
    if (big) ctx.setLineDash([px(4), px(3)]);
    for (let ci = 0; ci < pal.length; ci++) {
      ctx.beginPath();
      let any = false;
      for (const [id, s] of c.slots) {
        if ((id - 1) % pal.length !== ci) continue;
        const [sx, sy] = lerpPair(p, s, id, a);
        ctx.moveTo(sx + r, sy);
        ctx.arc(sx, sy, r, 0, TAU);
        any = true;
      }
      if (!any) continue;
      if (big) {
        ctx.strokeStyle = pal[ci];
        ctx.globalAlpha = 0.75;
        ctx.stroke();
      } else {
        ctx.fillStyle = pal[ci];
        ctx.globalAlpha = 0.35;
        ctx.fill();
      }
    }
    ctx.setLineDash([]);
    ctx.globalAlpha = 1;
    if (!big) return;
    // each follower's error: a faint line from it to its ghost
    ctx.beginPath();
    for (const [id, s] of c.slots) {
      const j = c.index.get(id);
      if (j === undefined) continue;
      const [sx, sy] = lerpPair(p, s, id, a);
      ctx.moveTo(X[j], Y[j]); ctx.lineTo(sx, sy);
    }
    ctx.strokeStyle = "rgba(255,255,255,0.22)";
    ctx.lineWidth = px(1);
    ctx.globalAlpha = 1;
    ctx.stroke();
  }

  function drawLinks() {
    const c = S.cur;
    ctx.beginPath();
    for (const [id, leader] of S.leaderOf) {
      const j = c.index.get(id), l = c.index.get(leader);
      if (j === undefined || l === undefined) continue;
      const dx = X[l] - X[j], dy = Y[l] - Y[j], d = Math.hypot(dx, dy);
      if (d < 1e-6) continue;
      const r = diameter() / 2, ux = dx / d, uy = dy / d;
      const ex = X[l] - ux * r, ey = Y[l] - uy * r, h = Math.min(px(7), d / 3);
      ctx.moveTo(X[j] + ux * r, Y[j] + uy * r); ctx.lineTo(ex, ey);
      ctx.moveTo(ex - ux * h - uy * h * 0.5, ey - uy * h + ux * h * 0.5); ctx.lineTo(ex, ey);
      ctx.lineTo(ex - ux * h + uy * h * 0.5, ey - uy * h - ux * h * 0.5);
    }
    ctx.strokeStyle = "rgba(220,230,245,0.45)";
    ctx.lineWidth = px(1.1);
    ctx.stroke();
  }

  function drawRays() {
    const c = S.cur, w = S.world, st = aliveOf();
    if (!w || !w.sensors.length || w.range * S.view.scale < 4) return;  // rays of 4 px: noise
    const r = diameter() / 2, range = w.range, th = w.sensors;
    const free = new Path2D(), hit = new Path2D(), dots = new Path2D();
    const dot = px(2.2);
    for (let k = 0; k < c.ids.length; k++) {
      const ir = c.ir[k], me = st.get(c.ids[k]);
      if (!ir || (me && me[3] === 0)) continue;  // a dead robot senses nothing
      for (let s = 0; s < th.length && s < ir.length; s++) {
        const ang = P[k] + th[s], ca = Math.cos(ang), sa = Math.sin(ang);
        const ox = X[k] + r * ca, oy = Y[k] + r * sa, d = ir[s];
        const path = d >= range - 1e-6 ? free : hit;
        path.moveTo(ox, oy); path.lineTo(ox + d * ca, oy + d * sa);
        if (path === hit) { dots.moveTo(ox + d * ca + dot, oy + d * sa); dots.arc(ox + d * ca, oy + d * sa, dot, 0, TAU); }
      }
    }
    ctx.lineWidth = px(1);
    ctx.strokeStyle = "rgba(120,200,255,0.15)";
    ctx.stroke(free);
    ctx.strokeStyle = "rgba(255,160,70,0.85)";
    ctx.stroke(hit);
    ctx.fillStyle = "#ffb060";
    ctx.fill(dots);
  }

  function aliveOf() {
    const m = new Map();
    if (S.status) for (const r of S.status.robots) m.set(r[0], r);
    return m;
  }

  function drawBodies() {
    const c = S.cur, pal = S.consts.palette, st = aliveOf();
    const r = Math.max(diameter() / 2, px(3.5)), n = c.ids.length;
    const dead = [], halted = [];
    for (let ci = 0; ci < pal.length; ci++) {
      ctx.beginPath();
      let any = false;
      for (let k = 0; k < n; k++) {
        const id = c.ids[k];
        if ((id - 1) % pal.length !== ci) continue;
        const s = st.get(id);
        if (s && s[3] === 0) { dead.push(k); continue; }
        if (s && s[5]) halted.push(k);
        ctx.moveTo(X[k] + r, Y[k]); ctx.arc(X[k], Y[k], r, 0, TAU);
        any = true;
      }
      if (any) { ctx.fillStyle = pal[ci]; ctx.fill(); }
    }
    if (dead.length) {
      ctx.beginPath();
      for (const k of dead) { ctx.moveTo(X[k] + r, Y[k]); ctx.arc(X[k], Y[k], r, 0, TAU); }
      ctx.fillStyle = "#3a4555"; ctx.fill();
      ctx.beginPath();
      for (const k of dead) {
        const q = r * 0.55;
        ctx.moveTo(X[k] - q, Y[k] - q); ctx.lineTo(X[k] + q, Y[k] + q);
        ctx.moveTo(X[k] - q, Y[k] + q); ctx.lineTo(X[k] + q, Y[k] - q);
      }
      ctx.strokeStyle = "#f0605d"; ctx.lineWidth = px(2); ctx.stroke();
    }
    // headings
    ctx.beginPath();
    for (let k = 0; k < n; k++) {
      const s = st.get(c.ids[k]);
      if (s && s[3] === 0) continue;
      ctx.moveTo(X[k], Y[k]); ctx.lineTo(X[k] + r * Math.cos(P[k]), Y[k] + r * Math.sin(P[k]));
    }
    ctx.strokeStyle = "rgba(255,255,255,0.92)"; ctx.lineWidth = px(2); ctx.lineCap = "round"; ctx.stroke();
    ctx.lineCap = "butt";
    // rings: the lead robot(s), halted robots, the selection
    const ring = (ks, rr, style, width, dash) => {
      if (!ks.length) return;
      ctx.beginPath();
      for (const k of ks) { ctx.moveTo(X[k] + rr, Y[k]); ctx.arc(X[k], Y[k], rr, 0, TAU); }
      ctx.strokeStyle = style; ctx.lineWidth = px(width); ctx.setLineDash(dash); ctx.stroke(); ctx.setLineDash([]);
    };
    ring([...S.leads].map((id) => c.index.get(id)).filter((k) => k !== undefined), r + px(3), "#ffd35c", 2, []);
    ring(halted, r + px(3), "#f2b84b", 2, [px(3), px(2)]);
    const sk = S.selected !== null ? c.index.get(S.selected) : undefined;
    if (sk !== undefined) ring([sk], r + px(7), "#ffffff", 1.5, []);
  }

  function drawScreenLayer(step) {
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const c = S.cur, v = S.view;
    // ids
    if (S.show.labels && diameter() * v.scale >= 9) {
      ctx.font = "11px system-ui, sans-serif";
      ctx.textAlign = "center";
      ctx.fillStyle = "rgba(230,238,248,0.9)";
      const r = Math.max(diameter() / 2 * v.scale, 3.5);
      for (let k = 0; k < c.ids.length; k++) {
        const [sx, sy] = toScreen(X[k], Y[k]);
        if (sx < -20 || sx > W + 20 || sy < -20 || sy > H + 20) continue;
        ctx.fillText(String(c.ids[k]), sx, sy - r - 5);
      }
    }
    // targets out of view: an arrow at the edge of the arena's area
    if (S.formation) {
      const A = avail();
      for (const t of S.formation.teams) {
        if (!t.target) continue;
        const [tx, ty] = toScreen(t.target[0], t.target[1]);
        const [mx, my] = [A.x + A.w / 2, A.y + A.h / 2];
        if (tx >= A.x && tx <= A.x + A.w && ty >= A.y && ty <= A.y + A.h) {
          ctx.fillStyle = "#f0605d"; ctx.textAlign = "left"; ctx.font = "11px system-ui, sans-serif";
          ctx.fillText("target", tx + 12, ty - 8);
          continue;
        }
        const ang = Math.atan2(ty - my, tx - mx), ca = Math.cos(ang), sa = Math.sin(ang);
        const f = Math.min((A.w / 2 - 30) / Math.abs(ca || 1e-9), (A.h / 2 - 24) / Math.abs(sa || 1e-9));
        const ex = mx + ca * f, ey = my + sa * f;
        ctx.save(); ctx.translate(ex, ey); ctx.rotate(ang);
        ctx.beginPath(); ctx.moveTo(10, 0); ctx.lineTo(-6, -7); ctx.lineTo(-6, 7); ctx.closePath();
        ctx.fillStyle = "#f0605d"; ctx.fill(); ctx.restore();
        const lead = c.index.get(t.lead);
        const d = lead !== undefined ? Math.hypot(t.target[0] - X[lead], t.target[1] - Y[lead]) : null;
        ctx.font = "11px system-ui, sans-serif"; ctx.textAlign = ca > 0.3 ? "right" : ca < -0.3 ? "left" : "center";
        ctx.fillText(d === null ? "target" : `target ${d.toFixed(1)} m`, ex - ca * 16, ey - sa * 16 + (sa > 0.3 ? -6 : 12));
      }
    }
    // scale bar
    const len = niceStep(70 / v.scale), bw = len * v.scale, A = avail();
    const x0 = W - 18 - bw, y0 = A.y + A.h - 10;
    ctx.strokeStyle = "rgba(220,230,245,0.8)"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(x0, y0 - 5); ctx.lineTo(x0, y0); ctx.lineTo(x0 + bw, y0); ctx.lineTo(x0 + bw, y0 - 5); ctx.stroke();
    ctx.fillStyle = "rgba(220,230,245,0.85)"; ctx.font = "11px system-ui, sans-serif"; ctx.textAlign = "center";
    ctx.fillText(len >= 1 ? `${len} m` : `${Math.round(len * 100)} cm`, x0 + bw / 2, y0 - 8);
    ctx.textAlign = "left"; ctx.fillStyle = "rgba(133,149,170,0.8)";
    ctx.fillText(`grid ${step >= 1 ? step + " m" : Math.round(step * 100) + " cm"}`, 14, A.y + A.h - 6);
  }

  // ?prof in the URL: milliseconds per drawing step, summed, in window.__prof
  const PROF = /[?&]prof\b/.test(location.search);
  window.__prof = {};
  function prof(name, fn) {
    if (!PROF) return fn();
    const t0 = performance.now(), out = fn();
    window.__prof[name] = (window.__prof[name] || 0) + performance.now() - t0;
    return out;
  }

  function draw(now) {
    resize();
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "#0e1520";
    ctx.fillRect(0, 0, W, H);
    if (!S.consts) return;
    if (!S.cur) {
      if (!S.view.ready) { S.view.goal = fitBox(false); updateView(now); }
      worldTransform(); drawGrid();
      return;
    }
    const a = interpolate(now);
    updateView(now);
    worldTransform();
    const step = prof("grid", drawGrid);
    if (S.show.trails) prof("trails", drawTrails);
    prof("obstacles", () => drawObstacles(a));
    drawTargets();
    if (S.show.slots) prof("slots", () => drawSlots(a));
    if (S.show.links) prof("links", drawLinks);
    if (S.show.rays) prof("rays", drawRays);
    prof("bodies", drawBodies);
    prof("labels", () => drawScreenLayer(step));
    if (S.mode === "live" && dataAge() > 2) {  // stale: dim, so nobody takes it for live
      ctx.fillStyle = "rgba(14,21,32,0.45)";
      ctx.fillRect(0, 0, W, H);
    }
  }

  // ---------------------------------------------------------------- the strip chart
  const ch = $("chart"), cx2 = ch.getContext("2d");
  let chartDirty = true, lastChart = 0;
  const TEAM_COLOURS = ["#58a6ff", "#ff9f43", "#4cc38a", "#c77dff"];
  function drawChart(now) {
    if (!chartDirty || now - lastChart < 100) return;
    chartDirty = false; lastChart = now;
    const w = Math.round(ch.clientWidth * dpr), h = Math.round(ch.clientHeight * dpr);
    if (w !== ch.width || h !== ch.height) { ch.width = w; ch.height = h; }
    const g = cx2, cw = w / dpr, chh = h / dpr;
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, cw, chh);
    const E = S.err, L = 38, R = 8, T = 4, B = 16;
    if (!E.t.length) return;
    const tEnd = E.t[E.t.length - 1], span = 60, tStart = Math.max(E.t[0], tEnd - span);
    const t1 = Math.max(tEnd, tStart + span), t0 = t1 - span;
    const teams = S.formation ? S.formation.teams : [];
    let ymax = 0;
    for (let k = 0; k < E.t.length; k++) if (E.t[k] >= t0) for (const e of E.e[k]) if (e !== null && e > ymax) ymax = e;
    for (const t of teams) if (t.spacing) ymax = Math.max(ymax, (S.consts.good || 0.1) * t.spacing * 1.5);
    ymax = Math.max(0.05, ymax * 1.1);
    const X2 = (t) => L + (t - t0) / (t1 - t0) * (cw - L - R), Y2 = (e) => T + (1 - e / ymax) * (chh - T - B);
    g.font = "10px ui-monospace, Menlo, Consolas, monospace"; g.fillStyle = "#8595aa"; g.strokeStyle = "rgba(140,170,210,0.12)"; g.lineWidth = 1;
    const ys = niceStep(ymax / 3);
    g.textAlign = "right";
    g.beginPath();
    for (let y = 0; y <= ymax + 1e-9; y += ys) { g.moveTo(L, Y2(y)); g.lineTo(cw - R, Y2(y)); g.fillText(y.toFixed(ys < 0.1 ? 2 : 1), L - 4, Y2(y) + 3); }
    g.textAlign = "center";
    for (let t = Math.ceil(t0 / 10) * 10; t <= t1; t += 10) {
      g.moveTo(X2(t), T); g.lineTo(X2(t), chh - B);
      const x = X2(t);
      if (x > L + 12) { g.textAlign = x > cw - R - 14 ? "right" : "center"; g.fillText(`${t} s`, Math.min(x, cw - R), chh - 3); }
    }
    g.stroke();
    // S changes
    g.strokeStyle = "rgba(88,166,255,0.6)"; g.setLineDash([3, 3]); g.beginPath();
    for (const t of S.marks) if (t >= t0 && t <= t1) { g.moveTo(X2(t), T); g.lineTo(X2(t), chh - B); }
    g.stroke(); g.setLineDash([]);
    const nTeams = Math.max(teams.length, E.e.length ? E.e[E.e.length - 1].length : 0);
    for (let j = 0; j < nTeams; j++) {
      const col = TEAM_COLOURS[j % TEAM_COLOURS.length];
      const sp = teams[j] && teams[j].spacing;
      if (sp) {  // "good formation": under 10 % of the spacing
        g.strokeStyle = col; g.globalAlpha = 0.45; g.setLineDash([5, 4]); g.beginPath();
        const yg = Y2((S.consts.good || 0.1) * sp); g.moveTo(L, yg); g.lineTo(cw - R, yg); g.stroke(); g.setLineDash([]); g.globalAlpha = 1;
      }
      g.strokeStyle = col; g.lineWidth = 1.6; g.beginPath();
      let pen = false;
      for (let k = 0; k < E.t.length; k++) {
        const t = E.t[k], e = E.e[k][j];
        if (t < t0 || e === null || e === undefined) { pen = false; continue; }
        const x = X2(t), y = Y2(Math.min(e, ymax));
        if (pen) g.lineTo(x, y); else g.moveTo(x, y);
        pen = true;
      }
      g.stroke();
    }
    const e = E.e[E.e.length - 1];
    setText($("chart-now"), e.map((x, j) => {
      const sp = teams[j] && teams[j].spacing;
      return x === null ? "-" : `${x.toFixed(3)}` + (sp ? ` (${(100 * x / sp).toFixed(1)} % of ${sp.toFixed(2)} m)` : "");
    }).join(" · "));
  }

  // ---------------------------------------------------------------- the loop, and fps
  let fpsCount = 0, fpsT0 = performance.now(), drawSum = 0, framesIn0 = 0;
  function loop(now) {
    const t0 = performance.now();
    try { draw(now); prof("chart", () => drawChart(now)); } catch (err) { console.error(err); }
    drawSum += performance.now() - t0;
    lastDraw = now;
    fpsCount++;
    window.__nDraw = (window.__nDraw || 0) + 1;
    if (now - fpsT0 >= 1000) {
      window.__fps = (fpsCount * 1000) / (now - fpsT0);
      window.__drawMs = drawSum / fpsCount;
      window.__framesIn = ((S.framesIn - framesIn0) * 1000) / (now - fpsT0);
      setText($("fps"), `${window.__fps.toFixed(0)} fps · ${window.__drawMs.toFixed(1)} ms/draw · ${window.__framesIn.toFixed(0)} frames/s in`);
      fpsT0 = now; fpsCount = 0; drawSum = 0; framesIn0 = S.framesIn;
    }
    requestAnimationFrame(loop);
  }

  // ---------------------------------------------------------------- mouse: pan, zoom, select
  let drag = null;
  cv.addEventListener("mousedown", (e) => { drag = { x: e.offsetX, y: e.offsetY, moved: false }; });
  window.addEventListener("mouseup", (e) => {
    cv.classList.remove("dragging");
    if (drag && !drag.moved && e.target === cv) pick(e.offsetX, e.offsetY);
    drag = null;
  });
  cv.addEventListener("mousemove", (e) => {
    if (!drag) return;
    const dx = e.offsetX - drag.x, dy = e.offsetY - drag.y;
    if (!drag.moved && Math.hypot(dx, dy) < 4) return;
    drag.moved = true;
    cv.classList.add("dragging");
    setFollow(false);
    S.view.cx -= dx / S.view.scale; S.view.cy += dy / S.view.scale;
    drag.x = e.offsetX; drag.y = e.offsetY;
  });
  cv.addEventListener("wheel", (e) => {
    e.preventDefault();
    setFollow(false);
    const [wx, wy] = toWorld(e.offsetX, e.offsetY);
    const f = Math.exp(-e.deltaY * 0.0015);
    S.view.scale = Math.min(2000, Math.max(0.5, S.view.scale * f));
    const [wx2, wy2] = toWorld(e.offsetX, e.offsetY);
    S.view.cx += wx - wx2; S.view.cy += wy - wy2;
  }, { passive: false });
  cv.addEventListener("dblclick", () => setFollow(true));
  function pick(sx, sy) {
    if (!S.cur) return;
    const [wx, wy] = toWorld(sx, sy), c = S.cur;
    let best = null, bd = Math.max(diameter(), 10 / S.view.scale);
    for (let k = 0; k < c.ids.length; k++) {
      const d = Math.hypot(X[k] - wx, Y[k] - wy);
      if (d < bd) { bd = d; best = c.ids[k]; }
    }
    select(best);
  }

  connect();
  requestAnimationFrame(loop);
})();
