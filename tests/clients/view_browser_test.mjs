// End to end in a real browser: markerfilld on loopback, `markerfill view --from` it, headless
// Chromium (puppeteer-core from clients/web/node_modules) on the page, `markerfill replay` of a
// complete recording with occluded markers. Checks that markers render, that an occluded marker
// is drawn as filled (colour, halo, label), that the screenshot is not blank, and that the page
// keeps going when the daemon is killed and restarted on the same port; then `markerfill view
// FILE` on a CSV written by `markerfill fill`.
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
  for (const name of ['daemon', 'daemon2', 'view', 'replay', 'replay2', 'fill', 'fileview']) {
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
const screen = await page.evaluate((p) => window.markerfillDebug.project(p), relb.position_mm);
await page.mouse.move(screen.x, screen.y);
// The tooltip follows on the next rendered frame (software WebGL on a busy machine can take
// a second).
const tooltipText = () => page.evaluate(() => { const t = document.getElementById('tooltip'); return t.hidden ? '' : t.textContent; });
await waitFor('the tooltip of the hovered filled marker', async () => (await tooltipText()).includes('Derrick:RELB'), 10000);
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
  const bg = [data[0], data[1], data[2]];
  let nonBackground = 0;
  for (let i = 0; i < data.length; i += 4) {
    if (near(i, f, 120)) filled++;
    if (near(i, o, 120)) observed++;
    if (!near(i, bg, 30)) nonBackground++;
    if (i % 64 === 0) distinct.add((data[i] >> 4) << 8 | (data[i + 1] >> 4) << 4 | (data[i + 2] >> 4));
  }
  return { width: c.width, height: c.height, filled, observed, nonBackground, distinct: distinct.size };
}, png, first.filled_color, first.observed_color);
console.log('screenshot pixels:', JSON.stringify(pixels));
if (pixels.nonBackground < 20000 || pixels.distinct < 20) await fail('the screenshot is (nearly) blank');
if (pixels.filled < 100) await fail('no filled-colour pixels in the screenshot');
if (pixels.observed < 500) await fail('no observed-colour pixels in the screenshot');

// Kill the daemon; restart it on the same ports; replay again. The page keeps its WebSocket
// (the viewer's ZeroMQ socket reconnects) and its counters advance under a new session.
daemon.child.kill('SIGTERM');
await exited(daemon.child);
await sleep(300);
daemon = await startDaemon('daemon2', daemon.input, daemon.output);
await sleep(800);  // ZeroMQ reconnect interval (100 ms by default) and subscription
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
if (pageErrors.length) await fail(`page errors: ${pageErrors.join(' | ')}`);
console.log('PASS');
await cleanup();
process.exit(0);
