// Measurement harness (not a ctest): the daemon's live-path latency with and without a viewer
// attached, on the same replay. Conditions: `none` (no subscriber), `view` (`markerfill view`
// subscribed, no browser), `browser` (`markerfill view` and a headless Chromium, software
// WebGL, on its page). Runs every condition ROUNDS times in rotating order, a fresh daemon with
// default settings each run, and prints each run's p50 / p99 from the daemon's final status
// line, then the medians per condition.
//
// Usage: node view_latency.mjs MARKERFILL MARKERFILLD INPUT WEB_DIR [RATE_HZ=240] [ROUNDS=3]
//        [CONDITIONS=none,view,browser]
import { spawn } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const [markerfill, markerfilld, input, webDir, rateArg, roundsArg, conditionsArg] = process.argv.slice(2);
const rate = rateArg || '240';
const rounds = Number(roundsArg || 3);
const conditions = (conditionsArg || 'none,view,browser').split(',');
const puppeteer = createRequire(path.resolve(webDir, 'package.json'))('puppeteer-core');
const work = fs.mkdtempSync(path.join(os.tmpdir(), 'markerfill-view-latency-'));
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const exited = (c) => new Promise((r) => (c.exitCode !== null ? r(c.exitCode) : c.once('exit', r)));

function start(name, cmd, args) {
  const file = path.join(work, `${name}.log`);
  const log = fs.openSync(file, 'w');
  const child = spawn(cmd, args, { stdio: ['ignore', log, log] });
  child.read = () => fs.readFileSync(file, 'utf8');
  return child;
}
async function until(predicate, ms = 10000) {
  for (const end = Date.now() + ms; Date.now() < end; await sleep(50)) {
    const v = predicate();
    if (v) return v;
  }
  throw new Error('timed out');
}

async function run(condition, index) {
  const withViewer = condition !== 'none';
  const daemon = start(`daemon${index}`, markerfilld, ['--input', 'tcp://127.0.0.1:*', '--output', 'tcp://127.0.0.1:*']);
  const [, inEp, outEp] = await until(() => daemon.read().match(/listening input=(\S+) output=(\S+)/));
  let view = null, browser = null, shown = 0;
  if (withViewer) {
    view = start(`view${index}`, markerfill, ['view', '--from', outEp, '--http', '127.0.0.1:0']);
    await until(() => view.read().match(/serving (http:\/\/\S+)/));
  }
  if (condition === 'browser') {
    browser = await puppeteer.launch({ executablePath: '/usr/bin/chromium', headless: true,
      args: ['--no-sandbox', '--disable-dev-shm-usage', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'] });
    const page = await browser.newPage();
    await page.setViewport({ width: 1280, height: 800 });
    await page.goto(view.read().match(/serving (http:\/\/\S+)/)[1]);
    browser.page = page;
  }
  await sleep(500);
  const replay = start(`replay${index}`, markerfill, ['replay', input, '--to', inEp, '--status-from', outEp, '--rate', rate]);
  await exited(replay);
  await sleep(500);
  if (browser) {
    shown = await browser.page.evaluate(() => window.markerfillStats.frames);
    await browser.close();
  }
  if (view) { view.kill('SIGTERM'); await exited(view); }
  daemon.kill('SIGTERM');
  await exited(daemon);
  const lines = daemon.read().split('\n').filter((l) => l.includes('live latency'));
  const m = lines[lines.length - 1].match(/frames in (\d+).*live latency p50 (\d+) ns p99 (\d+) ns/);
  return { frames_in: Number(m[1]), p50_ns: Number(m[2]), p99_ns: Number(m[3]), frames_shown: shown };
}

const results = Object.fromEntries(conditions.map((c) => [c, []]));
for (let i = 0; i < rounds; i++) {
  for (let k = 0; k < conditions.length; k++) {
    const condition = conditions[(i + k) % conditions.length];
    const r = await run(condition, `${i}${condition}`);
    results[condition].push(r);
    console.log(`${condition.padEnd(8)} ${JSON.stringify(r)}`);
  }
}
const median = (xs) => { const s = [...xs].sort((a, b) => a - b); const k = s.length >> 1; return s.length % 2 ? s[k] : (s[k - 1] + s[k]) / 2; };
for (const condition of conditions) {
  const rs = results[condition];
  console.log(`${condition.padEnd(8)} median p50 ${(median(rs.map((r) => r.p50_ns)) / 1e3).toFixed(1)} µs, ` +
              `median p99 ${(median(rs.map((r) => r.p99_ns)) / 1e3).toFixed(1)} µs over ${rs.length} runs`);
}
fs.rmSync(work, { recursive: true, force: true });
