// End to end in a real browser: markerfilld on loopback, `markerfill view --from` it, headless
// Chromium (puppeteer-core from clients/web/node_modules) on the page, `markerfill replay` of a
// complete recording with occluded markers. Checks that markers render, that an occluded marker
// is drawn as filled (colour, halo, label), that the screenshot is not blank, and that the page
// keeps going when the daemon is killed and restarted on the same port; then `markerfill view
// FILE` on a CSV written by `markerfill fill`. Also: sticks derived from the data and their
// toggle, all labels on a toggle, the axes gizmo with the data's up axis up, the "stream
// ended" badge staying after the stream's last frames, pause / step live and in a file, the
// status panel showing the new run's (and the new session's) model during its warm-up, and the
// camera following the subject through a file.
//
// Usage: node view_browser_test.mjs MARKERFILL MARKERFILLD INPUT WEB_DIR WORK_DIR [SCREENSHOT]
// Exit 77 (ctest SKIP_RETURN_CODE) when the daemon, Chromium or puppeteer-core is missing.
import { spawn } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import path from 'node:path';

const [markerfill, markerfilld, input, webDir, workDir, screenshotArg] = process.argv.slice(2);
const chromiumPath = process.env.MARKERFILL_CHROMIUM || '/usr/bin/chromium';
const screenshot = screenshotArg || path.join(workDir, 'viewer.png');

function skip(why) { console.log(`SKIP: ${why}`); process.exit(77); }
if (!markerfilld || !fs.existsSync(markerfilld)) skip(`markerfilld not built ('${markerfilld}')`);
if (!fs.existsSync(chromiumPath)) skip(`no Chromium at ${chromiumPath} (apt-get install chromium)`);
let puppeteer;
try {
  puppeteer = createRequire(path.resolve(webDir, 'package.json'))('puppeteer-core');
} catch (e) {
  skip(`puppeteer-core not installed in ${webDir} (npm ci there): ${e.message}`);
}

fs.rmSync(workDir, { recursive: true, force: true });
fs.mkdirSync(workDir, { recursive: true });
const children = [];
let browser = null;
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

function start(name, cmd, args) {
  const log = fs.openSync(path.join(workDir, `${name}.log`), 'w');
  const child = spawn(cmd, args, { stdio: ['ignore', log, log] });
  child.logName = name;
  children.push(child);
  return child;
}
const readLog = (name) => { try { return fs.readFileSync(path.join(workDir, `${name}.log`), 'utf8'); } catch { return ''; } };

async function cleanup() {
  if (browser) await browser.close().catch(() => {});
  for (const c of children) if (c.exitCode === null && c.signalCode === null) c.kill('SIGTERM');
}
async function fail(message) {
  console.log(`FAIL: ${message}`);
  for (const name of ['daemon', 'daemon2', 'view', 'replay', 'replay1b', 'replay2', 'fill', 'fileview', 'trcview']) {
    const text = readLog(name);
    if (text) console.log(`--- ${name} log\n${text.split('\n').slice(-15).join('\n')}`);
  }
  await cleanup();
  process.exit(1);
}
async function waitFor(what, predicate, timeoutMs) {
  const deadline = Date.now() + timeoutMs;
  while (Date.now() < deadline) {
    const value = await predicate();
    if (value) return value;
    await sleep(100);
  }
  return fail(`timed out waiting for ${what}`);
}
function exited(child) {
  return new Promise((resolve) => {
    if (child.exitCode !== null || child.signalCode !== null) resolve(child.exitCode);
    else child.once('exit', (code) => resolve(code));
  });
}

const daemonArgs = (inputEp, outputEp) => ['--input', inputEp, '--output', outputEp,
  '--status-interval-ms', '250', '--metadata-interval-ms', '500'];

async function startDaemon(name, inputEp, outputEp) {
  const child = start(name, markerfilld, daemonArgs(inputEp, outputEp));
  const line = await waitFor(`'listening' in the ${name} log`, () => {
    if (child.exitCode !== null) fail(`${name} exited ${child.exitCode}`);
    return readLog(name).match(/listening input=(\S+) output=(\S+)/);
  }, 10000);
  return { child, input: line[1], output: line[2] };
}

// Sticks join markers of one body segment: the head's four among themselves, none from a hand
// to a foot, none across the body between hand and hand.
async function checkSticks(where, names) {
  if (names.length < 20) await fail(`${where}: only ${names.length} sticks`);
  const has = (a, b) => names.includes(`${a}-${b}`) || names.includes(`${b}-${a}`);
  const head = ['LFHD', 'RFHD', 'LBHD', 'RBHD'];
  let headSticks = 0;
  for (const a of head) for (const b of head) if (a < b && has(a, b)) headSticks++;
  if (headSticks < 3) await fail(`${where}: the head's markers have ${headSticks} sticks among them`);
  const hand = /^(L|R)(FIN|WRA|WRB)$/, foot = /^(L|R)(TOE|HEE|ANK)$/;
  for (const s of names) {
    const [a, b] = s.split('-');
    if ((hand.test(a) && foot.test(b)) || (foot.test(a) && hand.test(b))) await fail(`${where}: stick ${s} joins a hand and a foot`);
    if (hand.test(a) && hand.test(b) && a[0] !== b[0]) await fail(`${where}: stick ${s} joins the two hands`);
  }
}
// The gizmo's label of the up axis sits above its origin, the other two not.
async function checkGizmo(where, upAxis) {
  const renders = (await stats()).renders;
  await waitFor(`${where}: the gizmo redrawn`, async () => (await stats()).renders >= renders + 2, 10000);
  const g = await page.evaluate(() => window.markerfillDebug.gizmo());
  if (!g.visible || g.up_axis !== upAxis) await fail(`${where}: gizmo ${JSON.stringify(g)}, expected up axis ${upAxis}`);
  const rise = g.axes.map((a) => g.origin.y - a.y);
  if (!(rise[upAxis] > 25) || rise.some((r, a) => a !== upAxis && r > 25) || g.axes.some((a) => a.hidden)) {
    await fail(`${where}: the gizmo does not show axis ${'xyz'[upAxis]} up (${JSON.stringify(g)})`);
  }
}
// During a new run's warm-up the panel shows that run's model, never the previous run's last.
async function checkWarmupPanel(what, previous) {
  const seen = (await stats()).warmup_models;
  console.log(`panel during the warm-up of ${what}: ${JSON.stringify(seen)} (before: '${previous}')`);
  if (!seen.length) await fail(`${what}: no warm-up frame was shown`);
  if (seen.includes(previous)) await fail(`${what}: the panel showed the previous run's model '${previous}' during the warm-up`);
  if (!seen.some((m) => m.startsWith('collecting'))) await fail(`${what}: the panel never said 'collecting' during the warm-up`);
}

// Ephemeral loopback ports first; the restart reuses them.
let daemon = await startDaemon('daemon', 'tcp://127.0.0.1:*', 'tcp://127.0.0.1:*');
console.log(`daemon input=${daemon.input} output=${daemon.output}`);

// The live topic: its warm-up frames (model not ready) are published as they arrive, so the
// page must flag them; smoothed warm-up frames only go out once the model exists.
const view = start('view', markerfill, ['view', '--from', daemon.output, '--http', '127.0.0.1:0',
                                        '--topic', 'live']);
const url = (await waitFor('the viewer URL', () => {
  if (view.exitCode !== null) fail(`markerfill view exited ${view.exitCode}`);
  return readLog('view').match(/serving (http:\/\/\S+)/);
}, 10000))[1];
console.log(`viewer ${url}`);

try {
  browser = await puppeteer.launch({
    executablePath: chromiumPath,
    headless: true,
    // --no-sandbox: the test may run as root (CI containers), where Chromium's sandbox refuses.
    args: ['--no-sandbox', '--disable-dev-shm-usage', '--use-angle=swiftshader',
           '--enable-unsafe-swiftshader', '--window-size=1280,800'],
  });
} catch (e) {
  await fail(`Chromium did not start: ${e.message}`);
}
const page = await browser.newPage();
await page.setViewport({ width: 1280, height: 800 });
const pageErrors = [];
page.on('pageerror', (e) => pageErrors.push(e.message));
page.on('console', (m) => { if (m.type() === 'error') pageErrors.push(m.text()); });
await page.goto(url, { waitUntil: 'load' });
const stats = () => page.evaluate(() => ({ ...window.markerfillStats }));
await waitFor('the page to connect its WebSocket', async () => (await stats()).connected, 10000);

// Three markers disappear for the last 392 frames (of 1092, 50 Hz) and stay hidden to the end,
// so the final frame on screen has them filled. 250 Hz: the replay takes 4.4 s.
const occlude = 'Derrick:RELB:700:392,Derrick:RFIN:700:392,Derrick:LKNE:800:292';
const replayArgs = (d) => ['replay', input, '--to', d.input, '--status-from', d.output,
                           '--stream', 'tennis', '--rate', '250', '--occlude', occlude];
await sleep(500);  // let the viewer's subscription reach the daemon
let replay = start('replay', markerfill, replayArgs(daemon));
if ((await exited(replay)) !== 0) await fail('markerfill replay failed');
await waitFor('filled markers on the page', async () => {
  const s = await stats();
  return s.filled >= 3 && s.last_source_frame >= 1000;
}, 20000);
await sleep(400);  // the last frames and a status message

const first = await stats();
console.log('after replay 1:', JSON.stringify(first));
if (first.markers !== 39) await fail(`expected 39 markers, the page has ${first.markers}`);
if (first.drawn < 36) await fail(`only ${first.drawn} markers drawn`);
if (first.warming_up_frames < 1) await fail('no frame was flagged as warming up');
if (!(first.trail_segments > 0)) await fail('the filled markers have no trail');

const drawn = await page.evaluate(() => window.markerfillDebug.markers());
for (const label of ['Derrick:RELB', 'Derrick:RFIN', 'Derrick:LKNE']) {
  const m = drawn.find((d) => d.label === label);
  if (!m) await fail(`marker ${label} is not on the page`);
  if (m.state !== 3) await fail(`${label} has state ${m.state}, expected 3 (filled_live)`);
  if (!m.visible) await fail(`${label} is filled but not drawn`);
  if (m.color !== first.filled_color) await fail(`${label} is drawn ${m.color}, not the filled colour ${first.filled_color}`);
  if (!(m.sd_mm > 0) || !(Math.abs(m.halo_radius_mm - (m.radius_mm + m.sd_mm)) < 1e-3 * m.halo_radius_mm)) {
    await fail(`${label}: the halo (${m.halo_radius_mm} mm) is not 1σ (${m.sd_mm} mm) beyond the marker (${m.radius_mm} mm)`);
  }
}
const observed = drawn.find((d) => d.label === 'Derrick:C7');
if (!observed || observed.color !== first.observed_color) await fail('an observed marker is not drawn in the observed colour');
const tags = await page.evaluate(() => [...document.querySelectorAll('.tag')].filter((t) => !t.hidden).map((t) => t.textContent));
if (!tags.includes('Derrick:RELB')) await fail(`no label next to the filled marker (tags: ${tags})`);
const p99 = await page.evaluate(() => document.getElementById('st-p99').textContent);
const model = await page.evaluate(() => document.getElementById('st-model').textContent);
if (p99 === '–' || !model.startsWith('ready')) await fail(`status panel incomplete: p99 '${p99}', model '${model}'`);

// Hover the filled marker: the tooltip names it.
const relb = drawn.find((d) => d.label === 'Derrick:RELB');
// The tooltip follows on the next rendered frame (software WebGL on a busy machine can take
// a second); the marker is projected again each time, as the camera may still be following
// the subject.
const tooltipText = () => page.evaluate(() => { const t = document.getElementById('tooltip'); return t.hidden ? '' : t.textContent; });
await waitFor('the tooltip of the hovered filled marker', async () => {
  const screen = await page.evaluate((p) => window.markerfillDebug.project(p), relb.position_mm);
  await page.mouse.move(screen.x, screen.y);
  await sleep(200);
  return (await tooltipText()).includes('Derrick:RELB');
}, 10000);
await page.mouse.move(5, 795);
await sleep(100);

// The screenshot: pixels of the marker colours, and not a blank page.
await page.screenshot({ path: screenshot });
const png = fs.readFileSync(screenshot).toString('base64');
const pixels = await page.evaluate(async (b64, filledHex, observedHex) => {
  const img = new Image();
  img.src = `data:image/png;base64,${b64}`;
  await img.decode();
  const c = document.createElement('canvas');
  c.width = img.width; c.height = img.height;
  const g = c.getContext('2d');
  g.drawImage(img, 0, 0);
  const data = g.getImageData(0, 0, c.width, c.height).data;
  const rgb = (hex) => [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16));
  const near = (i, [r, gg, b], tol) => Math.abs(data[i] - r) + Math.abs(data[i + 1] - gg) + Math.abs(data[i + 2] - b) < tol;
  const [f, o] = [rgb(filledHex), rgb(observedHex)];
  let filled = 0, observed = 0, distinct = new Set();
  // The axes gizmo's corner (GIZMO_PX 96, margin 14 in viewer.js): its red, green, blue.
  const axisPixels = [0, 0, 0];
  const axis = [[0xff, 0x5a, 0x5f], [0x4c, 0xd9, 0x7b], [0x4f, 0x8d, 0xff]];
  const bg = [data[0], data[1], data[2]];
  let nonBackground = 0;
  for (let i = 0; i < data.length; i += 4) {
    if (near(i, f, 120)) filled++;
    if (near(i, o, 120)) observed++;
    if (!near(i, bg, 30)) nonBackground++;
    if (i % 64 === 0) distinct.add((data[i] >> 4) << 8 | (data[i + 1] >> 4) << 4 | (data[i + 2] >> 4));
    const x = (i / 4) % c.width, y = Math.floor(i / 4 / c.width);
    if (x >= c.width - 110 && y >= c.height - 110) for (let a = 0; a < 3; a++) axisPixels[a] += near(i, axis[a], 60);
  }
  return { width: c.width, height: c.height, filled, observed, nonBackground, distinct: distinct.size, axisPixels };
}, png, first.filled_color, first.observed_color);
console.log('screenshot pixels:', JSON.stringify(pixels));
if (pixels.nonBackground < 20000 || pixels.distinct < 20) await fail('the screenshot is (nearly) blank');
if (pixels.filled < 100) await fail('no filled-colour pixels in the screenshot');
if (pixels.observed < 500) await fail('no observed-colour pixels in the screenshot');
if (Math.min(...pixels.axisPixels) < 30) await fail(`the axes gizmo is not drawn in its corner (${pixels.axisPixels})`);

// The "stream ended" badge: the end of stream reaches the page before the last frames (the
// viewer sends at most 60 frames a second); it must stay after them.
await waitFor('the stream-ended badge', async () => (await stats()).ended, 5000);
await sleep(1000);
const endState = await page.evaluate(() => ({ ...window.markerfillStats, hidden: document.getElementById('badge-ended').hidden }));
if (!endState.ended || endState.hidden) await fail('the stream-ended badge did not stay after the last frames');
if (endState.shown_source_frame !== 1092) await fail(`the last frame shown is ${endState.shown_source_frame}, not 1092`);

// Sticks: derived from the live frames, between markers of one segment; the toggle hides them.
const liveSticks = await page.evaluate(() => window.markerfillDebug.sticks());
const stickNames = liveSticks.map(([a, b]) => `${a.replace('Derrick:', '')}-${b.replace('Derrick:', '')}`);
console.log(`live sticks (${liveSticks.length}): ${stickNames.join(' ')}`);
await checkSticks('live', stickNames);
if (!(endState.sticks_drawn > 20)) await fail(`only ${endState.sticks_drawn} sticks drawn`);
await page.click('#opt-sticks');
await waitFor('the sticks hidden', async () => (await stats()).sticks_drawn === 0, 3000);
await page.click('#opt-sticks');
await waitFor('the sticks back', async () => (await stats()).sticks_drawn > 20, 3000);

// All labels on the toggle, the filled markers' only without.
await page.click('#opt-labels');
const allTags = await waitFor('a label on every marker', async () => {
  const s = await stats();
  return s.tags === s.drawn ? s : null;
}, 3000);
if (allTags.tags < 36) await fail(`all labels: ${allTags.tags} labels`);
await page.click('#opt-labels');
await waitFor('the filled markers\' labels only', async () => (await stats()).tags === 3, 3000);

// The axes gizmo: Z up for this C3D (the vertical axis), its toggle.
await checkGizmo('live', 2);
await page.click('#opt-axes');
if (!(await page.evaluate(() => window.markerfillDebug.gizmo().axes.every((a) => a.hidden)))) await fail('the axes toggle left the labels shown');
await page.click('#opt-axes');

// The next run on the same daemon (same session): the badge goes, the panel shows this run's
// model during its warm-up (not the last run's), and live pause / step.
const lastModel = await page.evaluate(() => document.getElementById('st-model').textContent);
await page.evaluate(() => { window.markerfillStats.warmup_models = []; });
const beforeB = await stats();
replay = start('replay1b', markerfill, replayArgs(daemon));
await waitFor('the next run on the page', async () => {
  const s = await stats();
  return s.run > beforeB.run && s.frames > beforeB.frames + 30 && s.shown_source_frame > 30 ? s : null;
}, 10000);
if (await page.evaluate(() => !document.getElementById('badge-ended').hidden)) await fail('the stream-ended badge still shows during the next run');
await page.click('#play');
const p0 = await stats();
await sleep(500);
const p1 = await stats();
if (!p1.paused) await fail('pause did not pause');
if (!(p1.frames > p0.frames)) await fail('no frames arrived while paused');
if (p1.shown_source_frame !== p0.shown_source_frame) await fail(`the frame shown changed while paused (${p0.shown_source_frame} → ${p1.shown_source_frame})`);
await page.click('#step-back');
const b1 = await stats();
if (!(b1.shown_source_frame < p1.shown_source_frame)) await fail(`step back showed ${b1.shown_source_frame} after ${p1.shown_source_frame}`);
await page.click('#step-forward');
if ((await stats()).shown_source_frame !== p1.shown_source_frame) await fail('step forward did not return to the frame');
await page.keyboard.press('ArrowLeft');
const back1 = (await stats()).shown_source_frame;
await page.keyboard.press('ArrowLeft');
const back2 = (await stats()).shown_source_frame;
if (back1 !== b1.shown_source_frame || !(back2 < back1)) {
  await fail(`two steps back with the arrow key: frames ${back1}, ${back2} after ${p1.shown_source_frame}`);
}
await page.click('#play');
await waitFor('live frames again after resuming', async () => {
  const s = await stats();
  return !s.paused && s.shown_source_frame > p1.shown_source_frame + 20;
}, 10000);
if ((await exited(replay)) !== 0) await fail('the second replay on the same daemon failed');
await waitFor('the stream-ended badge after the next run', async () => (await stats()).ended, 10000);
await checkWarmupPanel('the next run', lastModel);

// Kill the daemon; restart it on the same ports; replay again. The page keeps its WebSocket
// (the viewer's ZeroMQ socket reconnects) and its counters advance under a new session.
daemon.child.kill('SIGTERM');
await exited(daemon.child);
await sleep(300);
daemon = await startDaemon('daemon2', daemon.input, daemon.output);
await sleep(800);  // ZeroMQ reconnect interval (100 ms by default) and subscription
const beforeModel = await page.evaluate(() => document.getElementById('st-model').textContent);
await page.evaluate(() => { window.markerfillStats.warmup_models = []; });
const before = await stats();
replay = start('replay2', markerfill, replayArgs(daemon));
if ((await exited(replay)) !== 0) await fail('markerfill replay after the restart failed');
await waitFor('frames of the second session', async () => {
  const s = await stats();
  return s.frames > before.frames + 50 && s.sessions_seen >= 2 && s.filled >= 3;
}, 20000);
const after = await stats();
console.log('after restart:', JSON.stringify(after));
if (!after.connected || after.ws_opens !== 1) await fail(`the page lost its connection (ws_opens ${after.ws_opens})`);
if (after.session_id === first.session_id) await fail('no new session id after the restart');
await checkWarmupPanel('the restarted daemon', beforeModel);
if (pageErrors.length) await fail(`page errors: ${pageErrors.join(' | ')}`);

// `markerfill view FILE` on a CSV written by `markerfill fill` (states and sd columns, metres):
// the page opens on a filled frame and the slider moves through the trial.
const gappy = path.join(path.dirname(input), 'ktk_derrick_tennis-serve-nan.c3d');
const filledCsv = path.join(workDir, 'filled.csv');
const fill = start('fill', markerfill, ['fill', gappy, filledCsv, '-q']);
if ((await exited(fill)) !== 0) await fail('markerfill fill failed');
const fileView = start('fileview', markerfill, ['view', filledCsv, '--units', 'm', '--http', '127.0.0.1:0']);
const fileUrl = (await waitFor('the file viewer URL', () => {
  if (fileView.exitCode !== null) fail(`markerfill view FILE exited ${fileView.exitCode}`);
  return readLog('fileview').match(/serving (http:\/\/\S+)/);
}, 10000))[1];
await page.goto(fileUrl, { waitUntil: 'load' });
const opened = await waitFor('the trial on the page', async () => {
  const s = await stats();
  return s.mode === 'file' && s.trial_frames > 0 ? s : null;
}, 10000);
if (opened.markers !== 39 || opened.filled < 1) await fail(`file view: ${opened.markers} markers, ${opened.filled} filled`);
const filledMarker = (await page.evaluate(() => window.markerfillDebug.markers())).find((d) => d.state === 4);
if (!filledMarker || filledMarker.color !== opened.filled_color || !(filledMarker.sd_mm > 0)) {
  await fail(`file view: no filled marker drawn as filled with a 1σ (${JSON.stringify(filledMarker)})`);
}
// Positions in mm although the file is in metres: a person is more than 1000 mm tall.
const heights = (await page.evaluate(() => window.markerfillDebug.markers())).map((d) => d.position_mm[2]).filter(Number.isFinite);
if (Math.max(...heights) - Math.min(...heights) < 1000) await fail('file view: positions are not in mm');
await page.evaluate(() => {
  const slider = document.getElementById('slider');
  slider.value = '0';
  slider.dispatchEvent(new Event('input'));
});
const readout = await page.evaluate(() => document.getElementById('time-readout').textContent);
if (readout !== '1 / 1092') await fail(`file view: the slider shows '${readout}'`);
await page.click('#step-forward');
const stepped = await page.evaluate(() => document.getElementById('time-readout').textContent);
if (stepped !== '2 / 1092') await fail(`file view: step forward shows '${stepped}'`);

// Sticks of the whole trial; the gizmo; the camera following the subject.
const fileSticks = (await page.evaluate(() => window.markerfillDebug.sticks()))
  .map(([a, b]) => `${a.replace('Derrick:', '')}-${b.replace('Derrick:', '')}`);
console.log(`file sticks (${fileSticks.length}): ${fileSticks.join(' ')}`);
await checkSticks('file view', fileSticks);
await checkGizmo('file view', 2);
const follow = async (frame) => {
  await page.evaluate((f) => {
    const slider = document.getElementById('slider');
    slider.value = String(f);
    slider.dispatchEvent(new Event('input'));
  }, frame);
  await sleep(1500);
  return page.evaluate(() => ({ ...window.markerfillDebug.camera(), centroid: window.markerfillDebug.centroid() }));
};
const dist = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
const atStart = await follow(0);
const atEnd = await follow(1091);
console.log(`camera target at frame 1 ${atStart.target.map(Math.round)}, at frame 1092 ${atEnd.target.map(Math.round)}`);
if (dist(atStart.centroid, atEnd.centroid) < 200) await fail('file view: the subject does not move enough to check the camera');
for (const [name, at] of [['first', atStart], ['last', atEnd]]) {
  if (dist(at.target, at.centroid) > 50) await fail(`file view: the camera does not follow the subject at the ${name} frame (${dist(at.target, at.centroid).toFixed(0)} mm away)`);
}

// A Y-up file (OpenSim's TRC, from ../shared/data when it is there): the gizmo shows Y up.
const trc = path.resolve(path.dirname(input), '../../../shared/data/opensim_gait2392_subject01-walk1.trc');
if (!fs.existsSync(trc)) {
  console.log(`(no ${trc}: the Y-up check is skipped)`);
} else {
  const trcView = start('trcview', markerfill, ['view', trc, '--http', '127.0.0.1:0']);
  const trcUrl = (await waitFor('the TRC viewer URL', () => {
    if (trcView.exitCode !== null) fail(`markerfill view TRC exited ${trcView.exitCode}`);
    return readLog('trcview').match(/serving (http:\/\/\S+)/);
  }, 10000))[1];
  await page.goto(trcUrl, { waitUntil: 'load' });
  await waitFor('the TRC trial on the page', async () => (await stats()).trial_frames > 0, 10000);
  await checkGizmo('TRC view', 1);
}
if (pageErrors.length) await fail(`page errors: ${pageErrors.join(' | ')}`);
console.log('PASS');
await cleanup();
process.exit(0);
