// The viewer's sticks (clients/web/sticks.js), property test: random rigid bodies moving and
// turning independently, with 1 mm noise and random dropouts. Every stick must join two
// markers of the same body, and every marker of a body with at least two markers must get one.
// (view_browser_test.mjs checks the sticks of the bundled recording in the page.)
//
// Usage: node view_sticks_test.mjs WEB_DIR
import path from 'node:path';
import { pathToFileURL } from 'node:url';

const [webDir] = process.argv.slice(2);
const { deriveSticks } = await import(pathToFileURL(path.join(webDir, 'sticks.js')).href);

let failures = 0;
const fail = (m) => { console.log(`FAIL: ${m}`); failures++; };

// Deterministic pseudo-random numbers (xorshift32), so a failure can be replayed by its seed.
function rng(seed) {
  let s = seed >>> 0 || 1;
  return () => { s ^= s << 13; s >>>= 0; s ^= s >>> 17; s ^= s << 5; s >>>= 0; return s / 4294967296; };
}
function gauss(r) { return Math.sqrt(-2 * Math.log(r() + 1e-12)) * Math.cos(2 * Math.PI * r()); }

function rotation(ax, ay, az) {
  const [ca, sa, cb, sb, cc, sc] = [Math.cos(ax), Math.sin(ax), Math.cos(ay), Math.sin(ay), Math.cos(az), Math.sin(az)];
  const rx = [[1, 0, 0], [0, ca, -sa], [0, sa, ca]], ry = [[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]], rz = [[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]];
  const mul = (a, b) => a.map((row) => [0, 1, 2].map((j) => row.reduce((s, v, k) => s + v * b[k][j], 0)));
  return mul(rz, mul(ry, rx));
}

for (let seed = 1; seed <= 40; seed++) {
  const r = rng(seed * 7919);
  const bodies = 2 + Math.floor(r() * 5);
  const body = [];  // body index per marker
  const local = [];  // marker offsets in its body, mm
  for (let b = 0; b < bodies; b++) {
    const size = 1 + Math.floor(r() * 5);
    for (let m = 0; m < size; m++) {
      body.push(b);
      local.push([0, 1, 2].map(() => (r() - 0.5) * 300));
    }
  }
  const n = body.length;
  const frames = 100 + Math.floor(r() * 900);
  const phase = Array.from({ length: bodies }, () => [r() * 6, r() * 6, r() * 6, r() * 6]);
  const positions = new Float32Array(3 * n * frames);
  const dropout = r() * 0.5;
  for (let t = 0; t < frames; t++) {
    const poses = phase.map(([a, b, c, d]) => ({
      R: rotation(a + 0.01 * t * (1 + a), b + 0.013 * t, c + 0.007 * t * d),
      c: [1000 * Math.sin(0.004 * t + a), 1000 * Math.cos(0.003 * t + b), 900 + 400 * Math.sin(0.005 * t + c)],
    }));
    for (let i = 0; i < n; i++) {
      const { R, c } = poses[body[i]];
      const lost = r() < dropout;
      for (let a = 0; a < 3; a++) {
        const v = c[a] + R[a][0] * local[i][0] + R[a][1] * local[i][1] + R[a][2] * local[i][2];
        positions[3 * (t * n + i) + a] = lost ? NaN : v + gauss(r);
      }
    }
  }
  const sticks = deriveSticks(positions, n, frames);
  const degree = new Array(n).fill(0);
  for (const [i, j] of sticks) {
    if (!(i < j) || body[i] !== body[j]) fail(`seed ${seed}: stick ${i}-${j} joins bodies ${body[i]} and ${body[j]}`);
    degree[i]++; degree[j]++;
  }
  for (let i = 0; i < n; i++) {
    const mates = body.filter((b) => b === body[i]).length;
    if (mates >= 2 && degree[i] === 0) fail(`seed ${seed}: marker ${i} (body of ${mates}) has no stick`);
    if (degree[i] > 2 * (mates - 1)) fail(`seed ${seed}: marker ${i} has ${degree[i]} sticks`);
  }
}

// States: only observed samples (1) count; a filled sample that disagrees is ignored.
{
  const n = 2, frames = 50;
  const positions = new Float32Array(3 * n * frames);
  const states = new Uint8Array(n * frames).fill(1);
  for (let t = 0; t < frames; t++) {
    positions.set([t, 0, 0, t + 100, 0, 0], 3 * n * t);
    if (t % 2) { positions[3 * n * t + 3] = 5000 * t; states[n * t + 1] = 4; }
  }
  const sticks = deriveSticks(positions, n, frames, states);
  if (sticks.length !== 1) fail(`filled samples were counted: ${JSON.stringify(sticks)}`);
}

console.log(failures ? `${failures} failures` : 'PASS');
process.exit(failures ? 1 : 0);
