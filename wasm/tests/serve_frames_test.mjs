// `fpl serve` on an imported LeRobot dataset (AV1 camera video) with two annotators in two
// browsers (headless Debian Chromium through playwright-core), against the real web build: each
// page shows its pair's camera frames, fetched from the server (GET /api/frame); the frame on
// screen at step 3 matches the frame the ffmpeg CLI decodes from the dataset's video (mean
// absolute difference per channel under MAX_DIFF of 255); each labels its pair, and both stored
// labels name episodes whose dataset episode indices are the fixture's.
// Screenshots: FPL_SCREENSHOTS/web_serve_frames_<name>.png. Any missing piece is a failure.

import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { addAnnotators, launchBrowser, reporter, setUp, startServe } from './serve_common.mjs';

const CHROMIUM = process.env.FPL_CHROMIUM || '/usr/bin/chromium';
const dist = process.env.FPL_WEB_DIST;
const fplBin = process.env.FPL_BIN;
const fixtures = process.env.FPL_DATASET_FIXTURES;
const shots = process.env.FPL_SCREENSHOTS || 'screenshots';
// JPEG at quality 90 of these 84 x 84 frames differs from the decoded video by about 1 of 255.
const MAX_DIFF = 3;

const { fail, ok } = reporter('serve frames test');
const chromium = await setUp({ FPL_WEB_DIST: dist, FPL_BIN: fplBin, FPL_DATASET_FIXTURES: fixtures }, fail);

const work = fs.mkdtempSync(path.join(os.tmpdir(), 'fpl-serve-frames-'));
const project = path.join(work, 'imported');
const dataset = path.join(fixtures, 'lerobot_v30');
execFileSync(fplBin, ['import', dataset, '--project', project], { encoding: 'utf8' });
const index = JSON.parse(fs.readFileSync(path.join(project, 'episodes', 'index.json'), 'utf8'));
const byId = Object.fromEntries(index.map((m) => [m.id, m]));
const datasetIndices = JSON.parse(fs.readFileSync(path.join(fixtures, 'expected.json'), 'utf8')).lerobot_v30.map((e) => e.index);
const tokens = addAnnotators(fplBin, project, ['ann', 'bob']);

/** Frame `t` of episode `id`'s camera as the ffmpeg CLI decodes it from the dataset's video (RGB bytes). */
function ffmpegFrame(id, t) {
  const o = byId[id].origin;
  const cam = o.cameras[0];
  const n = Math.round(cam.from_timestamp * o.fps) + t;
  return execFileSync('ffmpeg', ['-loglevel', 'error', '-i', cam.file, '-vf', `select=eq(n\\,${n})`, '-vsync', '0',
    '-frames:v', '1', '-f', 'rawvideo', '-pix_fmt', 'rgb24', '-'], { maxBuffer: 1 << 24 });
}

const { server, port } = await startServe(fplBin, project, dist, fail);

const browsers = [];
let exitCode = 0;
try {
  const label = async (name) => {
    const browser = await launchBrowser(chromium, CHROMIUM);
    browsers.push(browser);
    const page = await (await browser.newContext({ viewport: { width: 1280, height: 800 } })).newPage();
    const lines = [];
    page.on('console', (m) => lines.push(`${m.type()}: ${m.text()}`));
    page.on('pageerror', (e) => lines.push(`pageerror: ${e.message}`));
    const waitFor = async (what, pred, timeout = 60000) => {
      const start = Date.now();
      for (;;) {
        const t = await page.evaluate(() => (window.fpl ? window.fpl.status_json() : null));
        const s = t ? JSON.parse(t) : null;
        if (s && pred(s)) return s;
        if (Date.now() - start > timeout) {
          fail(`${name}: timed out waiting for ${what}; status ${JSON.stringify(s)}; page said:\n${lines.slice(-20).join('\n')}`);
        }
        await page.waitForTimeout(50);
      }
    };
    await page.goto(`http://127.0.0.1:${port}/?token=${tokens[name]}`);
    let s = await waitFor('the pair and its first camera frames', (st) => st.pair && st.shown[0] && st.shown[1]);
    const [a, b] = s.pair;
    await page.mouse.click(300, 400);
    for (let k = 0; k < 3; k++) await page.keyboard.press('.');
    s = await waitFor('both frames at step 3', (st) => st.shown[0] && st.shown[0][2] === 3 && st.shown[1] && st.shown[1][2] === 3, 20000);
    for (const [side, id] of [[0, a], [1, b]]) {
      const [ep, , t, w, h] = s.shown[side];
      if (ep !== id || w !== 84 || h !== 84) fail(`${name}: side ${side} shows ${JSON.stringify(s.shown[side])}, expected ${id} at 84 x 84`);
      const shown = Buffer.from(await page.evaluate((i) => Array.from(window.fpl.shown_frame(i)), side));
      const want = ffmpegFrame(id, t);
      if (shown.length !== want.length) fail(`${name}: ${shown.length} bytes on screen, ffmpeg decoded ${want.length}`);
      let sum = 0;
      for (let i = 0; i < want.length; i++) sum += Math.abs(shown[i] - want[i]);
      const diff = sum / want.length;
      if (!(diff < MAX_DIFF)) fail(`${name}: ${id} step ${t} on screen differs from ffmpeg's frame by ${diff.toFixed(2)} of 255`);
      ok(`${name}: ${id} at step ${t} on screen is ffmpeg's frame to ${diff.toFixed(2)} of 255 on average`);
    }
    fs.mkdirSync(shots, { recursive: true });
    await page.screenshot({ path: path.join(shots, `web_serve_frames_${name}.png`) });
    await page.keyboard.press('e');
    await page.waitForTimeout(150);
    await page.keyboard.type('smooth motion', { delay: 20 });
    await page.keyboard.press('Enter');
    await waitFor('the typed axis', (st) => st.rows.length > 0 && st.rows[0][0] === 'smooth motion', 10000);
    await page.keyboard.press(name === 'ann' ? '1' : '3');
    await waitFor('the verdict', (st) => st.rows[0][1] !== null, 10000);
    await page.keyboard.press('Enter');
    return [a, b];
  };
  const [annPair, bobPair] = await Promise.all([label('ann'), label('bob')]);
  if ([...annPair].sort().join() === [...bobPair].sort().join()) fail(`both were handed ${annPair.join(' / ')}`);
  // The page sends a submitted pair on its next poll (every 200 ms): wait for both in the store.
  const storedPairs = () => {
    const file = path.join(project, 'preferences.jsonl');
    const lines = fs.existsSync(file) ? fs.readFileSync(file, 'utf8').split('\n').filter((l) => l.trim()) : [];
    return lines.map((l) => JSON.parse(l)).filter((e) => e.type === 'pair');
  };
  const start = Date.now();
  while (storedPairs().length < 2 && Date.now() - start < 30000) await new Promise((r) => setTimeout(r, 100));
  const pairs = storedPairs();
  if (pairs.length !== 2) fail(`the store holds ${pairs.length} pairs, expected 2`);
  for (const p of pairs) {
    const want = p.annotator === 'ann' ? annPair : bobPair;
    if ([p.a, p.b].sort().join() !== [...want].sort().join()) fail(`${p.annotator}'s stored pair ${p.a} / ${p.b} is not the one on screen`);
    const indices = [p.a, p.b].map((id) => byId[id] && byId[id].origin.episode_index);
    if (!indices.every((i) => datasetIndices.includes(i))) fail(`${p.annotator}'s pair ${p.a} / ${p.b} names dataset episodes ${indices}, not the fixture's ${datasetIndices}`);
    if (p.labels[0].axis !== 'smooth motion') fail(`${p.annotator}'s label is ${JSON.stringify(p.labels)}`);
    ok(`${p.annotator}'s label is stored on dataset episodes ${indices.join(' and ')}`);
  }
} catch (e) {
  console.error(`serve frames test: FAILED: ${e.stack || e}`);
  exitCode = 1;
} finally {
  for (const b of browsers) await b.close();
  server.kill();
  fs.rmSync(work, { recursive: true, force: true });
}
if (exitCode === 0) console.log('serve frames test: passed');
process.exit(exitCode);
