// What the two `fpl serve` browser tests share: annotators added to a project, the server started
// on a free port, and one headless Chromium per annotator (as two people at two machines: each
// page stays in the foreground; pages of one browser can be throttled while another has the focus).

import { spawn, execFileSync } from 'node:child_process';

/** The test's `fail` (says why, exits 1) and `ok`, prefixed with its name. */
export function reporter(prefix) {
  return {
    fail(msg) {
      console.error(`${prefix}: FAILED: ${msg}`);
      process.exit(1);
    },
    ok(msg) {
      console.log(`${prefix}: ok: ${msg}`);
    },
  };
}

/** Fails unless every variable of `vars` (name -> value) is set; then playwright-core's chromium. */
export async function setUp(vars, fail) {
  for (const [name, v] of Object.entries(vars)) {
    if (!v) fail(`${name} is not set (run this through scripts/test_web.sh)`);
  }
  try {
    return (await import('playwright-core')).chromium;
  } catch (e) {
    return fail(`playwright-core is not installed (scripts/setup.sh runs npm ci): ${e.message}`);
  }
}

/** Adds annotators `names` to `project`; their tokens by name. */
export function addAnnotators(fplBin, project, names) {
  const tokens = {};
  for (const name of names) {
    const out = execFileSync(fplBin, ['serve', 'add-annotator', name, '--project', project], { encoding: 'utf8' });
    tokens[name] = /^token (\w+)$/m.exec(out)[1];
  }
  return tokens;
}

/** `fpl serve` of `project` with the web build `dist` on 127.0.0.1; its process and port. It is
 * killed when this process exits, whatever the path (`fail` exits at once). */
export async function startServe(fplBin, project, dist, fail) {
  const server = spawn(fplBin, ['serve', '--project', project, '--bind', '127.0.0.1:0', '--web', dist], {
    stdio: ['ignore', 'pipe', 'inherit'],
  });
  process.on('exit', () => server.kill());
  const port = await new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error('fpl serve did not start in 20 s')), 20000);
    server.stdout.on('data', (d) => {
      const m = /listening on http:\/\/127\.0\.0\.1:(\d+)/.exec(String(d));
      if (m) { clearTimeout(timer); resolve(Number(m[1])); }
    });
    server.on('exit', (code) => reject(new Error(`fpl serve exited (${code})`)));
  }).catch((e) => fail(e.message));
  return { server, port };
}

/** One headless Chromium (WebGL2 on SwiftShader, never throttled in the background). */
export function launchBrowser(chromium, executablePath) {
  return chromium.launch({
    executablePath,
    headless: true,
    args: [
      '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync',
      '--disable-background-timer-throttling', '--disable-renderer-backgrounding',
      '--disable-backgrounding-occluded-windows',
      '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
    ],
  });
}
