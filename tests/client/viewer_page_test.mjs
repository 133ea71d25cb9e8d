// The live viewer in a real browser (Debian's chromium, headless, WebGL by SwiftShader), driven by
// puppeteer-core: the page loads from `ddm view`, receives snapshots, its 3D canvas is not blank,
// and a click on a slice adds a seed — the session's next snapshot has one more component.
//   node viewer_page_test.mjs URL SCREENSHOT.png CLICK_X,CLICK_Y,CLICK_Z
// Prints what it measured; exit status 0 when every check holds.
import { createRequire } from 'node:module';
import path from 'node:path';
// puppeteer-core from the viewer's npm packages (deploy/install-deps.sh installs them there).
const modules = process.env.DDM_VIEWER_NODE_MODULES || '/opt/ddm-tools/viewer/node_modules';
const require = createRequire(path.join(modules, '..', 'package.json'));
const puppeteer = require('puppeteer-core');

const [url, screenshot, click] = process.argv.slice(2);
// Snapshots the page must have received before the click (a session that converges at once
// sends fewer: DDM_MIN_SNAPSHOTS=1 for a picture of one).
const minSnapshots = Number(process.env.DDM_MIN_SNAPSHOTS || 10);
const target = click.split(',').map(Number);
const failures = [];
const check = (ok, what) => {
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`);
  if (!ok) failures.push(what);
};

const browser = await puppeteer.launch({
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  headless: true,
  // As root chromium needs --no-sandbox; WebGL without a GPU: SwiftShader.
  args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
    '--ignore-gpu-blocklist', '--window-size=1400,900'],
  defaultViewport: { width: 1400, height: 900 },
});
try {
  const page = await browser.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  await page.goto(url, { waitUntil: 'load', timeout: 60000 });
  await page.waitForFunction((n) => window.ddmViewer && window.ddmViewer.snapshots >= n &&
    window.ddmViewer.meshes >= 1, { timeout: 120000, polling: 200 }, minSnapshots);
  const snapshots = await page.evaluate(() => window.ddmViewer.snapshots);
  check(snapshots >= minSnapshots, `received ${snapshots} snapshots (>= ${minSnapshots})`);
  const stats = await page.evaluate(() => window.ddmViewer.canvasStats());
  console.log(`     3D canvas ${stats.width}×${stats.height}: mean ${stats.mean.toFixed(1)}, ` +
    `std ${stats.std.toFixed(1)}, ${(100 * stats.litFraction).toFixed(1)} % lit`);
  check(stats.std > 5 && stats.litFraction > 0.01, 'the WebGL canvas shows the mesh (not blank)');
  const before = await page.evaluate(() => window.ddmViewer.meta);
  const components = (m) => (m.labels.find((l) => l.label === 1) || {}).components || 0;
  check(components(before) === 1, `label 1 has ${components(before)} component before the click`);
  // A click on the axial slice at the second ball (LPS mm): a seed there.
  const at = await page.evaluate((p) => window.ddmViewer.pixelOf('axial', p), target);
  check(at !== null, 'the axial slice is drawn');
  await page.mouse.click(at.x, at.y);
  await page.waitForFunction(() => window.ddmViewer.lastEdit !== null, { timeout: 60000 });
  const revision = await page.evaluate(() => Number(window.ddmViewer.lastEdit.revision));
  check(revision >= 1, `the click's edit is revision ${revision}`);
  await page.waitForFunction((r) => {
    const m = window.ddmViewer.meta;
    const l = m && m.revision >= r && m.labels.find((x) => x.label === 1);
    return l && l.components === 2;
  }, { timeout: 60000, polling: 100 }, revision);
  const after = await page.evaluate(() => window.ddmViewer.meta);
  check(components(after) === 2, `label 1 has ${components(after)} components after the click`);
  // Let the new ball grow a little before the picture.
  await page.waitForFunction((i) => window.ddmViewer.meta.iteration >= i + 15, { timeout: 60000 },
    after.iteration);
  await new Promise((r) => setTimeout(r, 500));
  await page.screenshot({ path: screenshot });
  console.log(`     screenshot: ${screenshot}`);
  check(errors.length === 0, `no errors on the page${errors.length ? ': ' + errors.join('; ') : ''}`);
} finally {
  await browser.close();
}
if (failures.length) {
  console.log(`${failures.length} failed`);
  process.exit(1);
}
console.log('all checks passed');
