// Drives swarm view's page in headless Chromium for tests/test_view.py; prints one JSON line
// per step ({"step": ..., ...}) and exits 0, or prints {"error": ...} and exits 1.
//
//   node view_check.mjs live URL --robots 6 --shot OUT.png   robots appear and move; kill the
//                                                            lead from the page; re-plan shown
//   node view_check.mjs fps URL --robots 100 --shot OUT.png  frames per second of the page
//
// Chromium is Debian's (CHROMIUM, default /usr/bin/chromium): `npx playwright install` needs
// the internet. Every step is bounded in time; the browser is closed on every path.
import { chromium } from "playwright-core";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";

const [mode, url, ...rest] = process.argv.slice(2);
const opt = (name, dflt) => { const i = rest.indexOf(`--${name}`); return i >= 0 ? rest[i + 1] : dflt; };
const robots = +opt("robots", "6");
const shot = opt("shot", null);
const seconds = +opt("seconds", "6");
const say = (o) => console.log(JSON.stringify(o));
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

async function until(page, fn, arg, ms, what) {
  try {
    return await page.waitForFunction(fn, arg, { timeout: ms, polling: 100 });
  } catch (e) {
    const banner = await page.evaluate(() => document.getElementById("banner").textContent).catch(() => "?");
    throw new Error(`timed out after ${ms} ms waiting for ${what} (banner: ${banner})`);
  }
}

const snapshot = (page) => page.evaluate(() => {
  const S = window.__view, c = S.cur;
  return {
    tick: c ? c.tick : null, t: c ? c.t : null, n: c ? c.ids.length : 0,
    pos: c ? Object.fromEntries(c.ids.map((id, k) => [id, [c.pos[3 * k], c.pos[3 * k + 1]]])) : {},
    version: S.formation ? S.formation.version : null,
    lead: S.formation ? S.formation.teams[0].lead : null,
    panelLead: document.getElementById("lead").textContent,
    panelVersion: document.getElementById("version").textContent,
    rows: document.querySelectorAll("#robots tr").length,
    fps: window.__fps, drawMs: window.__drawMs, framesIn: window.__framesIn,
  };
});

async function fpsOver(page, secs) {
  const xs = [];
  for (let k = 0; k < secs; k++) {
    await sleep(1000);
    xs.push(await page.evaluate(() => [window.__fps, window.__drawMs, window.__framesIn]));
  }
  const fps = xs.map((x) => x[0]), sorted = [...fps].sort((a, b) => a - b);
  return { min: sorted[0], median: sorted[Math.floor(sorted.length / 2)],
           mean: fps.reduce((a, b) => a + b, 0) / fps.length, each: fps.map((x) => Math.round(x)),
           drawMs: Math.max(...xs.map((x) => x[1])), framesIn: xs.map((x) => x[2]).reduce((a, b) => a + b, 0) / xs.length };
}

async function live(page) {
  await until(page, (n) => window.__view.cur && window.__view.cur.ids.length >= n && window.__view.formation
    && document.querySelectorAll("#robots tr").length >= n, robots, 45000, `${robots} robots on the page and in the panel`);
  const a = await snapshot(page);
  say({ step: "robots", n: a.n, rows: a.rows, tick: a.tick, version: a.version, lead: a.lead });
  await sleep(2000);
  const b = await snapshot(page);
  const moved = Math.max(...Object.keys(b.pos).map((id) => a.pos[id] ? Math.hypot(b.pos[id][0] - a.pos[id][0], b.pos[id][1] - a.pos[id][1]) : 0));
  say({ step: "moving", ticks: b.tick - a.tick, moved_m: +moved.toFixed(3) });
  await sleep(Math.max(0, seconds * 1000 - 2000));  // let the formation settle before the kill
  const before = await snapshot(page);
  await page.click(`#robots tr[data-id="${before.lead}"] button.kill`, { timeout: 5000 });
  const t0 = Date.now();
  await until(page, ([v, lead]) => {
    const S = window.__view;
    return S.formation && S.formation.version > v && S.formation.teams[0].lead !== lead
      && document.getElementById("lead").textContent !== `R${lead}`;
  }, [before.version, before.lead], 15000, "a new S with a new lead on the page");
  const after = await snapshot(page);
  await until(page, (id) => {
    const tr = document.querySelector(`#robots tr[data-id="${id}"]`);
    return tr && tr.classList.contains("dead");
  }, before.lead, 10000, `robot ${before.lead} shown as lost`);
  const log = await page.evaluate(() => [...document.querySelectorAll("#log li")].slice(0, 6).map((li) => li.textContent));
  say({ step: "killed", killed: before.lead, version: [before.version, after.version], lead: after.lead,
        panel: [after.panelVersion, after.panelLead], ms: Date.now() - t0, log });
  await sleep(seconds * 1000);  // the survivors re-form: that is the picture
  const f = await fpsOver(page, 3);
  say({ step: "fps", ...f });
  if (shot) { await page.screenshot({ path: shot }); say({ step: "screenshot", path: shot }); }
  if (rest.includes("--stale")) {  // the test stops the swarm now: the page must say so
    const h = await until(page, () => {
      const b = document.getElementById("banner");
      return !b.hidden && /no data from the swarm for \d+ s/.test(b.textContent) && b.textContent;
    }, null, 30000, "the 'no data from the swarm' banner");
    const t0 = await page.evaluate(() => window.__view.cur.tick);
    await sleep(1500);
    const later = await page.evaluate(() => [document.getElementById("banner").textContent, window.__fps]);
    say({ step: "stale", banner: await h.jsonValue(), later: later[0], fps: later[1], tick: t0 });
  }
}

async function fps(page) {
  await until(page, (n) => window.__view.cur && window.__view.cur.ids.length >= n, robots, 120000, `${robots} robots on the page`);
  // measure the page while it plays, not while the server still reads the file
  await until(page, () => window.__view.replay && window.__view.replay.loaded, null, 120000, "the recording loaded");
  await page.evaluate(async () => {  // from the start, so that it plays all through the measurement
    for (const req of [{ op: "seek", t: 0 }, { op: "play" }]) {
      await fetch("api/play", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(req) });
    }
  });
  await sleep(3000);  // warm up: JIT, fonts, trails filling
  const s = await snapshot(page);
  const f = await fpsOver(page, seconds);
  const s2 = await snapshot(page);
  say({ step: "fps", robots: s.n, ...f, played_s: +(s2.t - s.t).toFixed(2) });
  if (shot) { await page.screenshot({ path: shot }); say({ step: "screenshot", path: shot }); }
}

const dir = fs.mkdtempSync(path.join(os.tmpdir(), "swarm-view-chromium-"));
let ctx = null;
try {
  ctx = await chromium.launchPersistentContext(dir, {
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    headless: true,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync"],
    viewport: { width: 1440, height: 900 },
    timeout: 30000,
  });
  const page = ctx.pages()[0] || await ctx.newPage();
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
  await page.goto(url, { timeout: 15000 });
  await (mode === "fps" ? fps(page) : live(page));
  say({ step: "done", page_errors: errors });
} catch (e) {
  say({ error: String(e && e.message || e) });
  process.exitCode = 1;
} finally {
  if (ctx) await ctx.close().catch(() => {});
  fs.rmSync(dir, { recursive: true, force: true });
}
