// Sticks between markers that move rigidly together, derived from the data: for every pair the
// spread (standard deviation) of their distance over the frames where both are observed; each
// marker keeps its few steadiest partners. No three.js here, so node can test it on its own
// (tests/clients/view_sticks_test.mjs).

export const STICK_DEFAULTS = {
  partners: 2,          // steadiest partners kept per marker
  max_sd_mm: 12,        // pairs whose distance varies more are not drawn (not rigid)
  max_frames: 600,      // frames sampled evenly from longer inputs
  min_overlap: 0.1,     // share of the sampled frames both markers must be observed in
};

// positions: frame-major x, y, z per marker (mm); states: one byte per sample or null, where
// only state 1 (observed) counts, else a finite position is observed. Returns [[i, j], …] with
// i < j, sorted.
export function deriveSticks(positions, n, frames, states = null, options = {}) {
  const o = { ...STICK_DEFAULTS, ...options };
  if (n < 2 || frames < 1) return [];
  const step = Math.max(1, Math.floor(frames / o.max_frames));
  const used = [];
  for (let t = 0; t < frames; t += step) used.push(t);
  const pairs = (n * (n - 1)) / 2;
  const count = new Uint32Array(pairs);
  const sum = new Float64Array(pairs);
  const sumSq = new Float64Array(pairs);
  const seen = new Uint8Array(n);
  const p = new Float64Array(3 * n);
  for (const t of used) {
    for (let i = 0; i < n; i++) {
      const at = 3 * (t * n + i);
      const x = positions[at], y = positions[at + 1], z = positions[at + 2];
      const observed = states ? states[t * n + i] === 1 : true;
      seen[i] = observed && Number.isFinite(x) && Number.isFinite(y) && Number.isFinite(z) ? 1 : 0;
      p[3 * i] = x; p[3 * i + 1] = y; p[3 * i + 2] = z;
    }
    let k = 0;
    for (let i = 0; i < n; i++) {
      if (!seen[i]) { k += n - 1 - i; continue; }
      for (let j = i + 1; j < n; j++, k++) {
        if (!seen[j]) continue;
        const dx = p[3 * i] - p[3 * j], dy = p[3 * i + 1] - p[3 * j + 1], dz = p[3 * i + 2] - p[3 * j + 2];
        const d = Math.sqrt(dx * dx + dy * dy + dz * dz);
        count[k]++; sum[k] += d; sumSq[k] += d * d;
      }
    }
  }
  const minCount = Math.max(10, Math.ceil(o.min_overlap * used.length));
  const sd = new Float64Array(pairs).fill(Infinity);
  for (let k = 0; k < pairs; k++) {
    if (count[k] < minCount) continue;
    const mean = sum[k] / count[k];
    sd[k] = Math.sqrt(Math.max(0, sumSq[k] / count[k] - mean * mean));
  }
  const index = (i, j) => (i < j ? i * n - (i * (i + 1)) / 2 + (j - i - 1) : index(j, i));
  const chosen = new Set();
  for (let i = 0; i < n; i++) {
    const candidates = [];
    for (let j = 0; j < n; j++) {
      if (j === i) continue;
      const k = index(i, j);
      if (sd[k] <= o.max_sd_mm) candidates.push([sd[k], j]);
    }
    candidates.sort((a, b) => a[0] - b[0]);
    for (const [, j] of candidates.slice(0, o.partners)) chosen.add(index(i, j));
  }
  const out = [];
  for (let i = 0; i < n; i++) for (let j = i + 1; j < n; j++) if (chosen.has(index(i, j))) out.push([i, j]);
  return out;
}
