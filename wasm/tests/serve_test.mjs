// `fpl serve` with two annotators in two browsers (headless Debian Chromium through
// playwright-core), against the real web build and a real project: each labels 5 pairs at the
// same time in the Annotate view; the project's store then holds 10 pairs, 5 per annotator, no
// pair labelled by both (overlap 1); a mark put by key (M) on ann's first label reaches the store;
// an undo in one page retracts only that person's last pair.
// Screenshots: FPL_SCREENSHOTS/web_serve_<name>.png. Any missing piece is a failure, never a skip.

import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { addAnnotators, launchBrowser, reporter, setUp, startServe } from './serve_common.mjs';

const CHROMIUM = process.env.FPL_CHROMIUM || '/usr/bin/chromium';
const dist = process.env.FPL_WEB_DIST;
const fplBin = process.env.FPL_BIN;
const shots = process.env.FPL_SCREENSHOTS || 'screenshots';

const { fail, ok } = reporter('serve test');
const chromium = await setUp({ FPL_WEB_DIST: dist, FPL_BIN: fplBin }, fail);

// A project of 8 demos and two annotators.
const work = fs.mkdtempSync(path.join(os.tmpdir(), 'fpl-serve-'));
const project = path.join(work, 'project');
execFileSync(fplBin, ['demos', '--task', 'bimodal-square', '--n', '8', '--seed', '3', '--project', project], { encoding: 'utf8' });
const tokens = addAnnotators(fplBin, project, ['ann', 'bob']);
const { server, port } = await startServe(fplBin, project, dist, fail);

/** The store's active pairs (pairs minus retracted ones). */
function activePairs() {
  const file = path.join(project, 'preferences.jsonl');
  const lines = fs.existsSync(file) ? fs.readFileSync(file, 'utf8').split('\n').filter((l) => l.trim()) : [];
  const entries = lines.map((l) => JSON.parse(l));
  const retracted = new Set(entries.filter((e) => e.type === 'retract').map((e) => e.retracts));
  return entries.filter((e) => e.type === 'pair' && !retracted.has(e.id));
}

const launch = () => launchBrowser(chromium, CHROMIUM);
const browsers = [];
let exitCode = 0;
try {
  const pages = {};
  for (const name of ['ann', 'bob']) {
    const browser = await launch();
    browsers.push(browser);
    const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
    const page = await context.newPage();
    const lines = [];
    page.on('console', (m) => lines.push(`${m.type()}: ${m.text()}`));
    page.on('pageerror', (e) => lines.push(`pageerror: ${e.message}`));
    pages[name] = { page, lines };
  }
  const status = async (page) => {
    const t = await page.evaluate(() => (window.fpl ? window.fpl.status_json() : null));
    return t ? JSON.parse(t) : null;
  };
  const waitFor = async (name, what, pred, timeout = 60000) => {
    const { page, lines } = pages[name];
    const start = Date.now();
    for (;;) {
      const s = await status(page);
      if (s && pred(s)) return s;
      if (Date.now() - start > timeout) {
        const bar = await page.evaluate(() => document.getElementById('status').textContent);
        fail(`${name}: timed out waiting for ${what}; status ${JSON.stringify(s)}; bar "${bar}"; page said:\n${lines.slice(-20).join('\n')}`);
      }
      await page.waitForTimeout(50);
    }
  };

  // Each annotator labels 5 pairs, both at once.
  const label = async (name) => {
    const { page } = pages[name];
    await page.goto(`http://127.0.0.1:${port}/?token=${tokens[name]}`);
    let s = await waitFor(name, 'the first pair from the server', (st) => st.bundle && st.pair);
    const seen = [];
    for (let i = 0; i < 5; i++) {
      const bundle = s.bundle;
      seen.push(s.pair.slice().sort().join(' / '));
      await page.mouse.click(300, 400);
      if (!(s.rows.length > 0 && s.rows[0][0] === 'speed')) {
        await page.keyboard.press('e');
        await page.waitForTimeout(150);
        await page.keyboard.type('speed', { delay: 20 });
        await page.keyboard.press('Enter');
        s = await waitFor(name, 'the typed axis', (st) => st.rows.length > 0 && st.rows[0][0] === 'speed', 10000);
      }
      if (name === 'ann' && i === 0) {
        // Three frames on, then M: "it happened here" on episode A of this row.
        for (let k = 0; k < 3; k++) await page.keyboard.press('.');
        await page.keyboard.press('m');
        await waitFor(name, 'the mark', (st) => st.rows[0][2] === 1, 10000);
      }
      await page.keyboard.press(name === 'ann' ? '1' : '3');
      await waitFor(name, 'the verdict', (st) => st.rows[0][1] !== null, 10000);
      await page.keyboard.press('Enter');
      s = await waitFor(name, `pair ${i + 2} from the server`, (st) => st.bundle && st.bundle !== bundle && st.pair, 30000);
    }
    return seen;
  };
  const [annSeen, bobSeen] = await Promise.all([label('ann'), label('bob')]);
  const stored = activePairs();
  if (stored.length !== 10) fail(`the store holds ${stored.length} active pairs, expected 10: ${JSON.stringify(stored)}`);
  for (const name of ['ann', 'bob']) {
    const mine = stored.filter((p) => p.annotator === name);
    if (mine.length !== 5) fail(`${name} has ${mine.length} pairs in the store, expected 5`);
    const want = name === 'ann' ? 'A' : 'B';
    if (!mine.every((p) => p.labels.length === 1 && p.labels[0].axis === 'speed' && p.labels[0].verdict === want)) {
      fail(`${name}'s labels are not "speed" = ${want}: ${JSON.stringify(mine.map((p) => p.labels))}`);
    }
  }
  const marked = stored.filter((p) => p.labels.some((l) => (l.marks || []).length > 0));
  const wantMarks = JSON.stringify([{ side: 'a', step: 3 }]);
  if (marked.length !== 1 || marked[0].annotator !== 'ann' || JSON.stringify(marked[0].labels[0].marks) !== wantMarks) {
    fail(`expected one stored label with marks ${wantMarks} (ann's first), got ${JSON.stringify(marked.map((p) => [p.annotator, p.labels]))}`);
  }
  ok(`the mark ann put by key (M at step 3 of A) is in the store with the label`);
  const keys = new Set(stored.map((p) => [p.a, p.b].sort().join(' / ')));
  if (keys.size !== 10) fail(`a pair was labelled by both annotators: ${[...keys].join(', ')}`);
  const both = annSeen.filter((k) => bobSeen.includes(k));
  if (both.length) fail(`both pages showed ${both.join(', ')}`);
  ok(`two annotators labelled 5 pairs each at once: 10 distinct pairs in the store, each with its annotator`);
  fs.mkdirSync(shots, { recursive: true });
  for (const name of ['ann', 'bob']) {
    await pages[name].page.screenshot({ path: path.join(shots, `web_serve_${name}.png`) });
  }

  // An undo in bob's page takes back bob's newest pair only.
  const bobsLast = stored.filter((p) => p.annotator === 'bob').pop();
  await pages.bob.page.click('#undo-server');
  const start = Date.now();
  while (activePairs().length !== 9) {
    if (Date.now() - start > 10000) fail(`after bob's undo the store holds ${activePairs().length} pairs, expected 9`);
    await new Promise((r) => setTimeout(r, 50));
  }
  const after = activePairs();
  if (after.filter((p) => p.annotator === 'ann').length !== 5) fail("bob's undo took one of ann's pairs");
  if (after.some((p) => p.id === bobsLast.id)) fail(`bob's undo did not retract bob's newest pair ${bobsLast.id}`);
  const s = await waitFor('bob', 'the undone pair back on screen', (st) => st.pair && [...st.pair].sort().join(' / ') === [bobsLast.a, bobsLast.b].sort().join(' / '), 20000);
  ok(`bob's undo retracted ${bobsLast.id} only; it is back on bob's screen (${s.pair.join(' vs ')})`);
} catch (e) {
  console.error(`serve test: FAILED: ${e.stack || e}`);
  exitCode = 1;
} finally {
  for (const b of browsers) await b.close();
  server.kill();
  fs.rmSync(work, { recursive: true, force: true });
}
if (exitCode === 0) console.log('serve test: passed');
process.exit(exitCode);
