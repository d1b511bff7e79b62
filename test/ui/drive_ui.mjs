// Drives `salt ui` in Debian's chromium through playwright-core (from src/salt_ui/web/node_modules).
// Usage: node drive_ui.mjs CONFIG_JSON   (prints one JSON line with the results on stdout)
// CONFIG: { url, pictures, scenario: "refine" | "reopen" | "scale", carSegments, tinySegment,
//           wallSegment, groundSegment, clickSegments }
import { createRequire } from 'node:module';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const require = createRequire(join(here, '..', '..', 'src', 'salt_ui', 'web', 'package.json'));
const { chromium } = require('playwright-core');

const config = JSON.parse(process.argv[2]);
const result = { scenario: config.scenario, steps: [], clicks: [] };
const log = (step) => { result.steps.push(step); process.stderr.write(`drive_ui: ${step}\n`); };

const browser = await chromium.launch({
  executablePath: config.chromium || '/usr/bin/chromium',
  headless: true,
  args: ['--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-component-update',
    '--disable-sync', '--no-first-run', '--enable-unsafe-swiftshader'],
});
const page = await browser.newPage({ viewport: { width: 1400, height: 860 } });
const consoleErrors = [];
page.on('console', (msg) => { if (msg.type() === 'error') consoleErrors.push(msg.text()); });
page.on('pageerror', (err) => consoleErrors.push(String(err)));
// No network: anything but the salt ui server is refused.
const origin = new URL(config.url).origin;
const offsite = [];
await page.route('**/*', (route) => {
  if (route.request().url().startsWith(origin)) return route.continue();
  offsite.push(route.request().url());
  return route.abort();
});

async function idle() {
  await page.waitForFunction(() => !window.saltUi.busy(), null, { timeout: 60000 });
  const status = await page.$eval('#status', (el) => ({ text: el.textContent, kind: el.className }));
  if (status.kind === 'error') throw new Error(`page error: ${status.text}`);
  return status.text;
}

async function shot(name) {
  if (!config.pictures) return;
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  await page.screenshot({ path: join(config.pictures, name) });
  log(`screenshot ${name}`);
}

async function selectClass(id) {
  await page.fill('#class-filter', '');
  await page.click(`#classes li[data-id="${id}"] .name`);
}

async function clickSegment(segment) {
  const pixel = await page.evaluate((s) => window.saltUi.findSegmentPixel(s), segment);
  if (!pixel) throw new Error(`segment ${segment} has no clickable display point in this view`);
  const before = await page.evaluate(() => window.saltUi.timings.clicks.length);
  await page.mouse.click(pixel.pageX, pixel.pageY);
  await page.waitForFunction((n) => window.saltUi.timings.clicks.length > n, before, { timeout: 30000 });
  const status = await idle();
  const ms = await page.evaluate(() => window.saltUi.timings.lastClickMs);
  const { lastClickServerMs: serverMs, lastClickConfirmedMs: confirmedMs, lastClickParts: parts } = await page.evaluate(() => window.saltUi.timings);
  result.clicks.push({ segment, ms, confirmedMs, serverMs, parts });
  log(`  parts ${JSON.stringify(parts)}`);
  log(`click segment ${segment}: re-coloured in ${ms.toFixed(1)} ms, server confirmed at ${confirmedMs.toFixed(1)} ms (server ${serverMs} ms) — ${status}`);
}

// Labels (uint32) of the display points of a segment, as the page holds them.
const segmentLabels = (segment) => page.evaluate((s) => {
  const { state } = window.saltUi; const out = [];
  for (let i = 0; i < state.count; i++) if (state.presegment[i] === s) out.push(state.labels[i]);
  return out;
}, segment);

const labelDigest = () => page.evaluate(() => {
  const { state } = window.saltUi; let h = 0;
  for (let i = 0; i < state.count; i++) h = (Math.imul(h, 31) + state.labels[i] + i) >>> 0;
  return { count: state.count, digest: h };
});

async function open() {
  const began = Date.now();
  await page.goto(config.url);
  await page.waitForFunction(() => window.saltUi && window.saltUi.ready, null, { timeout: 120000 });
  result.readyEpochMs = Date.now();
  result.pageOpenMs = result.readyEpochMs - began;
  result.pageReadyMs = await page.evaluate(() => window.saltUi.timings.readyMs);
  result.displayPoints = await page.evaluate(() => window.saltUi.state.count);
  log(`page ready in ${result.pageOpenMs} ms with ${result.displayPoints} display points`);
}

try {
  await open();
  if (config.scenario === 'refine') {
    await shot('ui-01-presegments.png');
    const [carA, carB, carC] = config.carSegments;
    await selectClass(10); // car
    for (const segment of [carA, carB, carC]) await clickSegment(segment);
    await selectClass(50); // building
    await clickSegment(config.wallSegment);
    await selectClass(40); // road
    await clickSegment(config.groundSegment);
    await shot('ui-02-classes.png');

    // Frame window slider: frames 1..3 only, then back to all frames with F.
    const allCount = await page.evaluate(() => window.saltUi.state.count);
    await page.locator('#frame-start').fill('1');
    await idle();
    result.windowAfterSlider = await page.evaluate(() => [...window.saltUi.state.window]);
    result.windowCount = await page.evaluate(() => window.saltUi.state.count);
    await page.keyboard.press('f');
    await page.waitForFunction((n) => window.saltUi.state.count === n, allCount, { timeout: 60000 });
    await idle();
    log(`frame window ${result.windowAfterSlider}: ${result.windowCount} of ${allCount} display points`);

    // Hide the road class (H on the current class), count hidden points, show all again (U).
    await selectClass(40);
    await page.keyboard.press('h');
    result.hiddenRoad = await page.evaluate(() => window.saltUi.state.hiddenFlags.reduce((a, b) => a + b, 0));
    result.roadDisplayPoints = (await segmentLabels(config.groundSegment)).length;
    await shot('ui-02b-road-hidden.png');
    await page.keyboard.press('u');
    result.hiddenAfterShowAll = await page.evaluate(() => window.saltUi.state.hiddenFlags.reduce((a, b) => a + b, 0));

    // A user class from the form.
    await page.click('#add-class summary');
    await page.fill('#new-class-name', 'traffic-cone');
    await page.fill('#new-class-color', '#ff7f00');
    await page.check('#new-class-inst');
    await page.click('#new-class-add');
    result.addClassStatus = await idle();
    result.userClass = await page.evaluate(() => window.saltUi.state.classes.find((c) => c.name === 'traffic-cone'));
    log(`user class: ${result.addClassStatus}`);

    // Lasso around car C with "vegetation", then undo it.
    await page.keyboard.press('l');
    await selectClass(70);
    const box = await page.evaluate((s) => {
      const { state, screenOf } = window.saltUi; let x0 = 1e9; let y0 = 1e9; let x1 = -1e9; let y1 = -1e9;
      for (let i = 0; i < state.count; i++) {
        if (state.presegment[i] !== s) continue;
        const [x, y] = screenOf(i); x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y);
      }
      const rect = document.querySelector('#stage canvas').getBoundingClientRect();
      return { x0: x0 + rect.left - 3, y0: y0 + rect.top - 3, x1: x1 + rect.left + 3, y1: y1 + rect.top + 3 };
    }, carC);
    await page.mouse.move(box.x0, box.y0);
    await page.mouse.down();
    for (const [x, y] of [[box.x1, box.y0], [box.x1, box.y1], [box.x0, box.y1], [box.x0, box.y0 + 1]]) {
      await page.mouse.move(x, y, { steps: 6 });
    }
    await page.mouse.up();
    result.lassoStatus = await idle();
    result.lassoCarC = await segmentLabels(carC);
    log(`lasso: ${result.lassoStatus}`);
    await page.keyboard.press('Control+z');
    result.undoStatus = await idle();
    result.afterUndoCarC = await segmentLabels(carC);
    log(`undo: ${result.undoStatus}`);
    await page.keyboard.press('p');

    // Auto Instance (button), then merge car B into car A.
    await page.click('#auto-instance');
    result.autoStatus = await idle();
    log(`auto instance: ${result.autoStatus}`);
    result.instancesAfterAuto = {};
    for (const segment of [carA, carB, carC, config.tinySegment]) {
      result.instancesAfterAuto[segment] = [...new Set((await segmentLabels(segment)).map((l) => l >>> 16))];
    }
    await shot('ui-03-instances.png');
    await page.keyboard.press('m');
    for (const segment of [carA, carB]) {
      const pixel = await page.evaluate((s) => window.saltUi.findSegmentPixel(s), segment);
      if (!pixel) throw new Error(`segment ${segment} not clickable for merge`);
      await page.mouse.click(pixel.pageX, pixel.pageY);
      result.mergeStatus = await idle();
    }
    log(`merge: ${result.mergeStatus}`);

    // Split: lasso the left half (on screen) of car C; that part gets a new instance id.
    await page.keyboard.press('x');
    const half = await page.evaluate((s) => {
      const { state, screenOf } = window.saltUi; const xs = []; const ys = [];
      for (let i = 0; i < state.count; i++) if (state.presegment[i] === s) { const [x, y] = screenOf(i); xs.push(x); ys.push(y); }
      const rect = document.querySelector('#stage canvas').getBoundingClientRect();
      const x0 = Math.min(...xs); const x1 = Math.max(...xs); const y0 = Math.min(...ys); const y1 = Math.max(...ys);
      return { x0: x0 + rect.left - 3, xm: (x0 + x1) / 2 + rect.left, y0: y0 + rect.top - 3, y1: y1 + rect.top + 3 };
    }, carC);
    await page.mouse.move(half.x0, half.y0);
    await page.mouse.down();
    for (const [x, y] of [[half.xm, half.y0], [half.xm, half.y1], [half.x0, half.y1], [half.x0, half.y0 + 1]]) {
      await page.mouse.move(x, y, { steps: 6 });
    }
    await page.mouse.up();
    result.splitStatus = await idle();
    result.splitCarC = [...new Set((await segmentLabels(carC)).map((l) => l >>> 16))].sort((a, b) => a - b);
    log(`split: ${result.splitStatus}`);
    await page.keyboard.press('p');

    await page.keyboard.press('Control+s');
    await page.waitForFunction(() => /saved/.test(document.querySelector('#status').textContent), null, { timeout: 60000 });
    result.saveStatus = await idle();
    log(`save: ${result.saveStatus}`);
    await page.keyboard.press('c');
    await shot('ui-04-saved-classes.png');
    result.digest = await labelDigest();
  } else if (config.scenario === 'reopen') {
    await page.keyboard.press('i');
    await shot('ui-05-reopened-instances.png');
    result.digest = await labelDigest();
  } else if (config.scenario === 'scale') {
    await shot('ui-scale-open.png');
    await selectClass(10);
    for (const segment of config.clickSegments) await clickSegment(segment);
    await shot('ui-scale-clicked.png');
    // The click drew only the changed points over the last frame: a full redraw must look the same.
    await page.evaluate(() => window.saltUi.redraw());
    await shot('ui-scale-clicked-full-redraw.png');
  }
  result.consoleErrors = consoleErrors;
  result.offsite = offsite;
  result.ok = true;
} catch (err) {
  result.ok = false;
  result.error = String(err && err.stack ? err.stack : err);
  result.consoleErrors = consoleErrors;
  try { if (config.pictures) await page.screenshot({ path: join(config.pictures, `ui-failure-${config.scenario}.png`) }); } catch { /* ignore */ }
} finally {
  await browser.close();
}
process.stdout.write(`${JSON.stringify(result)}\n`);
process.exit(result.ok ? 0 : 1);
