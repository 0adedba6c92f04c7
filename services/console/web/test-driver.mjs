// Drives Debian's chromium headless for tests/console.rs through playwright-core: one JSON
// command per line on stdin, one JSON answer per line on stdout ({"ok": true, "value"} or
// {"ok": false, "error"}). The Rust test decides what to do and checks the answers; this script
// only carries the commands to the browser.
//   {"cmd": "open", "url": U}                 launch chromium (CHROMIUM or /usr/bin/chromium) once, load U in a new page
//   {"cmd": "eval", "js": EXPR}               the value of EXPR in the page
//   {"cmd": "wait", "js": EXPR, "ms": N}      wait until EXPR is truthy (its value)
//   {"cmd": "click", "selector": S}
//   {"cmd": "key", "key": K}                  e.g. "Space", "Control+Enter"
//   {"cmd": "drag", "from": [x, y], "to": [x, y]}  a mouse drag
//   {"cmd": "screenshot", "path": P, "selector": S?}
//   {"cmd": "canvas"}                         pixel statistics of the 3D view's canvas
//   {"cmd": "errors"}                         console errors and page errors so far
//   {"cmd": "close"}
import { chromium } from "playwright-core";
import readline from "node:readline";

let browser = null;
let page = null;
const errors = [];

const out = (v) => process.stdout.write(`${JSON.stringify(v)}\n`);

async function run(c) {
  switch (c.cmd) {
    case "open": {
      // one browser for the session; a second open replaces the page
      if (!browser) {
        browser = await chromium.launch({
          executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
          headless: true,
          args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"],
        });
      }
      if (page) await page.close();
      page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
      page.on("console", (m) => {
        if (m.type() === "error") errors.push(`console: ${m.text()}`);
      });
      page.on("pageerror", (e) => errors.push(`page: ${e.message}`));
      await page.goto(c.url, { waitUntil: "load" });
      return null;
    }
    case "eval":
      return page.evaluate(c.js);
    case "wait": {
      const h = await page.waitForFunction(c.js, null, { timeout: c.ms ?? 10000, polling: 20 });
      return h.jsonValue();
    }
    case "click":
      await page.click(c.selector);
      return null;
    case "drag": {
      // press at `from`, move to `to` in 10 steps, release (CSS pixels of the page)
      await page.mouse.move(c.from[0], c.from[1]);
      await page.mouse.down();
      await page.mouse.move(c.to[0], c.to[1], { steps: 10 });
      await page.mouse.up();
      return null;
    }
    case "key":
      await page.keyboard.press(c.key);
      return null;
    case "screenshot":
      if (c.selector) await page.locator(c.selector).screenshot({ path: c.path });
      else await page.screenshot({ path: c.path });
      return null;
    case "canvas":
      return page.evaluate(() => {
        const src = document.querySelector("#view canvas");
        const w = 160;
        const h = Math.max(1, Math.round((160 * src.height) / src.width));
        const c2 = document.createElement("canvas");
        c2.width = w;
        c2.height = h;
        const g = c2.getContext("2d");
        g.drawImage(src, 0, 0, w, h);
        const d = g.getImageData(0, 0, w, h).data;
        const colors = new Set();
        let nonBackground = 0;
        const [r0, g0, b0] = [d[0], d[1], d[2]];
        for (let i = 0; i < d.length; i += 4) {
          colors.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
          if (Math.abs(d[i] - r0) + Math.abs(d[i + 1] - g0) + Math.abs(d[i + 2] - b0) > 24) nonBackground++;
        }
        return { width: src.width, height: src.height, colors: colors.size, non_background: nonBackground / (w * h) };
      });
    case "errors":
      return errors;
    case "close":
      if (browser) await browser.close();
      browser = null;
      return null;
    default:
      throw new Error(`unknown command ${c.cmd}`);
  }
}

const rl = readline.createInterface({ input: process.stdin });
let chain = Promise.resolve();
rl.on("line", (line) => {
  chain = chain.then(async () => {
    try {
      const value = await run(JSON.parse(line));
      out({ ok: true, value: value ?? null });
    } catch (e) {
      out({ ok: false, error: String(e && e.message ? e.message : e) });
    }
  });
});
rl.on("close", () => {
  chain.then(async () => {
    if (browser) await browser.close();
    process.exit(0);
  });
});
