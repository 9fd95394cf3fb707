// Opens a monocap report in headless Chromium (playwright-core), waits for the 3D view,
// shows frame FRAME with the slider, and writes the canvas and the whole page as PNGs.
// usage: node viewer_shot.js REPORT.html FRAME CANVAS.png PAGE.png
// Prints one JSON line: {"ready": bool, "errors": [...], "label": "...", "frames": [...]}.
const { chromium } = require('playwright-core');

(async () => {
  const [html, frame, canvasPng, pagePng] = process.argv.slice(2);
  const browser = await chromium.launch({
    executablePath: process.env.MONOCAP_CHROMIUM || '/usr/bin/chromium',
    args: ['--no-sandbox', '--disable-gpu', '--use-angle=swiftshader',
      '--enable-unsafe-swiftshader', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--no-first-run'],
  });
  const errors = [];
  const page = await browser.newPage({ viewport: { width: 1200, height: 900 } });
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('requestfailed', (r) => errors.push('request failed: ' + r.url().slice(0, 80)));
  await page.goto('file://' + html);
  let ready = true;
  try {
    await page.waitForFunction(() => window.monocapViewer && window.monocapViewer.ready,
                               null, { timeout: 60000 });
  } catch (e) { ready = false; errors.push(String(e)); }
  let label = '';
  let frames = [];
  if (ready) {
    // Move the slider as a user does (an input event), then read what the page shows.
    await page.locator('#mc-slider').fill(String(frame));
    label = await page.locator('#mc-label').textContent();
    frames = await page.evaluate(() => window.monocapViewer.frames);
    await page.locator('#mc-viewer').scrollIntoViewIfNeeded();
    // The canvas's own pixels as the screen shows them (its box, rounded to whole pixels).
    const box = await page.locator('#mc-canvas').boundingBox();
    const size = await page.evaluate(() => {
      const c = document.getElementById('mc-canvas');
      return { width: c.width, height: c.height };
    });
    await page.screenshot({ path: canvasPng,
      clip: { x: Math.round(box.x), y: Math.round(box.y), ...size } });
    await page.locator('#mc-viewer').screenshot({ path: pagePng });
  }
  console.log(JSON.stringify({ ready, errors, label, frames,
    status: await page.locator('#mc-status').textContent() }));
  await browser.close();
})();
