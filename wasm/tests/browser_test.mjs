// Browser test of the web build: headless Debian Chromium driven by playwright-core.
//
// Serves the folder scripts/build_web.sh wrote (FPL_WEB_DIST) with python3 -m http.server, loads
// the page, opens the bundled example project, types an axis, presses a verdict key, submits,
// downloads the preference file and checks it (and that `fpl prefs import` merges it into a copy
// of the example project), reloads the page and checks nothing was lost, shows the Inspect
// curves, and checks that a file that is not a bundle and a bundle of a newer schema show an
// error in the page. Screenshots go to FPL_SCREENSHOTS/web_*.png (default screenshots/); timings to FPL_WEB_REPORT (JSON).
// Any missing piece is a failure with a message, never a skip.

import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const CHROMIUM = process.env.FPL_CHROMIUM || '/usr/bin/chromium';
const dist = process.env.FPL_WEB_DIST;
const fplBin = process.env.FPL_BIN;
const example = process.env.FPL_WEB_EXAMPLE;
const shots = process.env.FPL_SCREENSHOTS || 'screenshots';
const report = process.env.FPL_WEB_REPORT;

function fail(msg) {
  console.error(`browser test: FAILED: ${msg}`);
  process.exit(1);
}
function ok(msg) {
  console.log(`browser test: ok: ${msg}`);
}

for (const [name, v] of Object.entries({ FPL_WEB_DIST: dist, FPL_BIN: fplBin, FPL_WEB_EXAMPLE: example })) {
  if (!v) fail(`${name} is not set (run this through scripts/test_web.sh)`);
}
for (const f of ['index.html', 'fpl_web.js', 'fpl_web_bg.wasm', 'example.fplweb']) {
  if (!fs.existsSync(path.join(dist, f))) fail(`${path.join(dist, f)} is missing (scripts/build_web.sh writes it)`);
}
if (!fs.existsSync(CHROMIUM)) fail(`${CHROMIUM} is missing (scripts/setup.sh installs the Debian package chromium)`);
let chromium;
try {
  ({ chromium } = await import('playwright-core'));
} catch (e) {
  fail(`playwright-core is not installed (scripts/setup.sh runs npm ci): ${e.message}`);
}

// --- a static server on a free port --------------------------------------------------------------
const server = spawn('python3', ['-u', '-m', 'http.server', '0', '--bind', '127.0.0.1', '--directory', dist], {
  stdio: ['ignore', 'pipe', 'pipe'],
});
const port = await new Promise((resolve, reject) => {
  const timer = setTimeout(() => reject(new Error('the static server did not start in 10 s')), 10000);
  server.stdout.on('data', (d) => {
    const m = /port (\d+)/.exec(String(d));
    if (m) { clearTimeout(timer); resolve(Number(m[1])); }
  });
  server.on('exit', (code) => reject(new Error(`the static server exited (${code})`)));
}).catch((e) => fail(e.message));
const url = `http://127.0.0.1:${port}/index.html`;

const userDir = fs.mkdtempSync(path.join(os.tmpdir(), 'fpl-chromium-'));
const browser = await chromium.launchPersistentContext(userDir, {
  executablePath: CHROMIUM,
  headless: true,
  viewport: { width: 1280, height: 800 },
  acceptDownloads: true,
  args: [
    '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync',
    // WebGL2 without a GPU: ANGLE on SwiftShader (the 3D view and egui draw through wgpu's GL backend).
    '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
  ],
});
const timings = {};
let exitCode = 0;
try {
  const page = browser.pages()[0] || (await browser.newPage());
  const consoleLines = [];
  page.on('console', (m) => consoleLines.push(`${m.type()}: ${m.text()}`));
  page.on('pageerror', (e) => consoleLines.push(`pageerror: ${e.message}`));
  const status = async () => JSON.parse(await page.evaluate(() => window.fpl.status_json()));
  const waitFor = async (what, pred, timeout = 60000) => {
    const start = Date.now();
    for (;;) {
      const s = await page.evaluate(() => (window.fpl ? window.fpl.status_json() : null)).then((t) => (t ? JSON.parse(t) : null));
      if (s && pred(s)) return s;
      if (Date.now() - start > timeout) {
        fail(`timed out waiting for ${what}; status ${JSON.stringify(s)}; page said:\n${consoleLines.slice(-20).join('\n')}`);
      }
      await page.waitForTimeout(50);
    }
  };
  const pageStatus = () => page.evaluate(() => {
    const el = document.getElementById('status');
    return { text: el.textContent, error: el.classList.contains('error') };
  });
  // The page reads a picked file asynchronously: wait until its status line says `re`.
  const waitForPageError = async (re, timeout = 10000) => {
    const start = Date.now();
    for (;;) {
      const ps = await pageStatus();
      if (ps.error && re.test(ps.text)) return ps;
      if (Date.now() - start > timeout) fail(`the page did not show an error matching ${re}: ${JSON.stringify(ps)}`);
      await page.waitForTimeout(50);
    }
  };

  // Load: time to the first frame the app draws (performance.now() at its first update).
  const t0 = Date.now();
  await page.goto(url);
  let s = await waitFor('the first frame', (st) => st.frames > 0);
  timings.first_frame_ms = s.first_frame_ms;
  timings.first_frame_wall_ms = Date.now() - t0;
  if (!s.renderer) fail('the 3D renderer was not installed (no wgpu render state)');
  ok(`first frame at ${s.first_frame_ms.toFixed(0)} ms after navigation start (renderer installed)`);

  // Open the bundled example project.
  const t1 = Date.now();
  await page.click('#open-example');
  s = await waitFor('the example project with a pair on screen', (st) => st.bundle && st.pair);
  timings.open_example_ms = Date.now() - t1;
  ok(`example project open: ${s.episodes} episodes, pair ${s.pair.join(' vs ')}`);
  const pair = s.pair;

  // Focus the canvas (a click on the 3D view), E edits the selected axis row, type, leave it.
  await page.mouse.click(300, 400);
  await page.keyboard.press('e');
  await page.waitForTimeout(200);
  await page.keyboard.type('speed', { delay: 30 });
  await page.keyboard.press('Enter');
  s = await waitFor('the typed axis', (st) => st.rows.length > 0 && st.rows[0][0] === 'speed', 10000);
  await page.keyboard.press('1');
  s = await waitFor('verdict A on "speed"', (st) => st.rows[0][1] === 'A', 10000);
  await page.waitForTimeout(300);
  fs.mkdirSync(shots, { recursive: true });
  await page.screenshot({ path: path.join(shots, 'web_annotate.png') });
  ok(`typed axis "speed", pressed 1 (A); screenshot ${path.join(shots, 'web_annotate.png')}`);
  await page.keyboard.press('Enter');
  s = await waitFor('the submitted pair', (st) => st.pairs_here === 1, 10000);
  ok(`submitted; next pair ${s.pair ? s.pair.join(' vs ') : '(none)'}`);

  // Download the preference file and check what it holds.
  const [download] = await Promise.all([page.waitForEvent('download'), page.click('#download')]);
  const file = path.join(userDir, download.suggestedFilename());
  await download.saveAs(file);
  const lines = fs.readFileSync(file, 'utf8').split('\n').filter((l) => l.trim());
  if (lines.length !== 1) fail(`the preference file has ${lines.length} lines, expected 1:\n${lines.join('\n')}`);
  const rec = JSON.parse(lines[0]);
  if (rec.schema !== 1 || rec.type !== 'pair') fail(`bad record head: ${lines[0]}`);
  if (rec.a !== pair[0] || rec.b !== pair[1]) fail(`the record names ${rec.a} vs ${rec.b}, the page showed ${pair.join(' vs ')}`);
  if (rec.labels.length !== 1 || rec.labels[0].axis !== 'speed' || rec.labels[0].verdict !== 'A') {
    fail(`the record's labels are ${JSON.stringify(rec.labels)}, expected speed = A`);
  }
  if (!(rec.ended_unix_ms >= rec.started_unix_ms && rec.started_unix_ms > 1.6e12)) {
    fail(`the record's wall-clock times are wrong: ${rec.started_unix_ms} .. ${rec.ended_unix_ms}`);
  }
  ok(`downloaded ${download.suggestedFilename()}: ${lines[0]}`);

  // `fpl prefs import` merges it into (a copy of) the example project.
  const copy = fs.mkdtempSync(path.join(os.tmpdir(), 'fpl-web-import-'));
  fs.cpSync(example, copy, { recursive: true });
  const out = execFileSync(fplBin, ['prefs', 'import', '--project', copy, file], { encoding: 'utf8' });
  if (!/imported 1 pairs/.test(out)) fail(`fpl prefs import said: ${out}`);
  ok(`fpl prefs import: ${out.trim()}`);
  fs.rmSync(copy, { recursive: true, force: true });

  // A verdict on the next pair, not submitted: a reload must lose neither it nor the submitted pair.
  await page.mouse.click(300, 400);
  await page.keyboard.press('3');
  s = await waitFor('verdict B on the next pair', (st) => st.rows[0] && st.rows[0][1] === 'B', 10000);
  const draftPair = s.pair;
  await page.waitForTimeout(200);
  await page.reload();
  await waitFor('the first frame after reload', (st) => st.frames > 0);
  await page.click('#open-example');
  s = await waitFor('the example project after reload', (st) => st.bundle && st.pair);
  if (s.restored !== 1 || s.pairs_here !== 1) fail(`after reload: restored ${s.restored}, pairs here ${s.pairs_here}; expected 1 and 1`);
  if (s.pair[0] !== draftPair[0] || s.pair[1] !== draftPair[1] || s.rows[0][0] !== 'speed' || s.rows[0][1] !== 'B') {
    fail(`the unsubmitted verdict was lost on reload: ${JSON.stringify(s)}`);
  }
  if ((await page.evaluate(() => window.fpl.preferences_jsonl())).trim().split('\n').length !== 1) {
    fail('the preference file after reload does not hold the submitted pair');
  }
  ok('after reload: the submitted pair and the unsubmitted verdict are both back');

  // The Inspect view: the bundle's precomputed reward curves.
  await page.evaluate(() => window.fpl.show_view('inspect'));
  s = await waitFor('the Inspect curves', (st) => st.view === 'inspect' && st.curve_axes > 0, 10000);
  await page.waitForTimeout(300);
  await page.screenshot({ path: path.join(shots, 'web_inspect.png') });
  ok(`Inspect shows ${s.curve_axes} axes of curves; screenshot ${path.join(shots, 'web_inspect.png')}`);
  await page.evaluate(() => window.fpl.show_view('annotate'));

  // Bad input: not a bundle, then a bundle of a newer schema.
  await page.setInputFiles('#bundle-file', { name: 'notes.fplweb', mimeType: 'application/octet-stream', buffer: Buffer.from('these are not the episodes you are looking for') });
  let ps = await waitForPageError(/not an FPL project bundle/);
  ok(`a file that is not a bundle: "${ps.text}"`);
  const manifest = JSON.stringify({ format: 'fpl-web-bundle', schema_version: 99 });
  const header = Buffer.from(JSON.stringify({ __metadata__: { fpl_web_bundle: manifest } }));
  const len = Buffer.alloc(8);
  len.writeBigUInt64LE(BigInt(header.length));
  await page.setInputFiles('#bundle-file', { name: 'future.fplweb', mimeType: 'application/octet-stream', buffer: Buffer.concat([len, header]) });
  ps = await waitForPageError(/schema version 99, newer/);
  await page.waitForTimeout(300);
  await page.screenshot({ path: path.join(shots, 'web_error.png') });
  ok(`a bundle of a newer schema: "${ps.text}"`);
  s = await status();
  if (s.pairs_here !== 1) fail('the open project was lost when a bad bundle was picked');
} catch (e) {
  console.error(`browser test: FAILED: ${e.stack || e}`);
  exitCode = 1;
} finally {
  await browser.close();
  server.kill();
  fs.rmSync(userDir, { recursive: true, force: true });
}
if (exitCode === 0) {
  if (report) fs.writeFileSync(report, JSON.stringify(timings, null, 2) + '\n');
  console.log(`browser test: passed ${JSON.stringify(timings)}`);
}
process.exit(exitCode);
