// Runs the browser test's page (page.js) in headless Chromium, for tests/browser.rs.
//
// usage: node run.js MODULES_DIR CHROMIUM WS_URL TOPICS MIN TIMEOUT_S [READY_FILE]
//   MODULES_DIR  the folder whose node_modules holds the packages of package.json
//   CHROMIUM     the browser's executable (puppeteer-core downloads none)
//   WS_URL       the live view's URL, ws://HOST:PORT
//   TOPICS       comma-separated topics the page subscribes to
//   MIN          messages per topic after which the page is done
//   TIMEOUT_S    how long the page may take, from the moment it is opened
//   READY_FILE   if given, the page is opened only once this file exists (the live view's
//                live.ready), so the browser can start while the run starts
//
// It bundles page.js with esbuild (in memory), serves the page and its bundle from an HTTP
// server of its own on 127.0.0.1 (a page of an http origin, as the Foxglove app's is),
// starts Chromium headless (with --no-sandbox as root, where Chromium's sandbox cannot
// run), opens the page, waits until window.__result says done or the timeout passes, and
// prints one JSON document on stdout: the page's result, the browser's version, the
// packages' versions, the page's console and errors. Exit status 0 only if the page
// finished without an error, every topic got MIN messages and none failed its schema.
"use strict";
const fs = require("fs");
const http = require("http");
const path = require("path");
const { createRequire } = require("module");

const [modulesDir, chromium, wsUrl, topics, min, timeoutS, readyFile] = process.argv.slice(2);
if (timeoutS === undefined) {
  process.stderr.write("usage: node run.js MODULES_DIR CHROMIUM WS_URL TOPICS MIN TIMEOUT_S [READY_FILE]\n");
  process.exit(2);
}
const req = createRequire(path.join(path.resolve(modulesDir), "package.json"));
const esbuild = req("esbuild");
const puppeteer = req("puppeteer-core");
const version = (p) => req(`${p}/package.json`).version;
const PACKAGES = ["@foxglove/ws-protocol", "ajv", "esbuild", "puppeteer-core"];

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

async function bundle() {
  const out = await esbuild.build({
    entryPoints: [path.join(__dirname, "page.js")],
    bundle: true,
    write: false,
    format: "iife",
    platform: "browser",
    target: "es2022",
    nodePaths: [path.join(path.resolve(modulesDir), "node_modules")],
    logLevel: "silent",
  });
  return out.outputFiles[0].text;
}

function serve(js) {
  const html =
    '<!doctype html><html><head><meta charset="utf-8"><title>handarm live view: browser test</title></head>' +
    '<body><script src="page.js"></script></body></html>';
  const server = http.createServer((rq, rs) => {
    const p = new URL(rq.url, "http://x").pathname;
    if (p === "/" || p === "/index.html") {
      rs.writeHead(200, { "content-type": "text/html; charset=utf-8" }).end(html);
    } else if (p === "/page.js") {
      rs.writeHead(200, { "content-type": "text/javascript; charset=utf-8" }).end(js);
    } else if (p === "/favicon.ico") {
      rs.writeHead(204).end();
    } else {
      rs.writeHead(404).end();
    }
  });
  return new Promise((resolve, reject) => {
    server.once("error", reject);
    server.listen(0, "127.0.0.1", () => resolve(server));
  });
}

async function waitForFile(f, deadline) {
  while (!fs.existsSync(f)) {
    if (Date.now() > deadline) throw new Error(`${f} did not appear`);
    await sleep(20);
  }
}

async function main() {
  const report = {
    ok: false,
    error: null,
    browser: null,
    packages: Object.fromEntries(PACKAGES.map((p) => [p, version(p)])),
    console: [],
    pageErrors: [],
    result: null,
  };
  let browser;
  let server;
  try {
    const js = await bundle();
    server = await serve(js);
    browser = await puppeteer.launch({
      executablePath: chromium,
      headless: true,
      args: (process.getuid && process.getuid() === 0 ? ["--no-sandbox"] : []).concat([
        "--headless=new",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--no-first-run",
        "--no-default-browser-check",
      ]),
      timeout: 60000,
    });
    report.browser = await browser.version();
    const page = await browser.newPage();
    page.on("console", (m) => report.console.push(`${m.type()}: ${m.text()}`));
    page.on("pageerror", (e) => report.pageErrors.push(`${e}`));
    if (readyFile) await waitForFile(readyFile, Date.now() + 120000);
    const q = new URLSearchParams({ ws: wsUrl, topics, min });
    const { port } = server.address();
    await page.goto(`http://127.0.0.1:${port}/?${q}`, { waitUntil: "load" });
    try {
      await page.waitForFunction(() => window.__result && window.__result.done, {
        timeout: Number(timeoutS) * 1000,
        polling: 100,
      });
    } catch (e) {
      report.error = `the page was not done after ${timeoutS} s`;
    }
    report.result = await page.evaluate(() => window.__result ?? null);
    const r = report.result;
    if (report.error === null && r === null) report.error = "the page set no window.__result";
    if (report.error === null && r.error !== null) report.error = `the page: ${r.error}`;
    if (report.error === null && report.pageErrors.length > 0) report.error = "the page threw";
    if (report.error === null && report.console.some((l) => l.startsWith("error:"))) {
      report.error = "the page logged an error";
    }
    if (report.error === null) {
      const short = topics.split(",").filter((t) => !((r.received[t] ?? 0) >= Number(min)));
      const bad = Object.values(r.invalid).reduce((a, b) => a + b, 0);
      if (short.length > 0) report.error = `fewer than ${min} messages on ${short}`;
      else if (bad > 0) report.error = `${bad} messages failed their schemas`;
    }
    report.ok = report.error === null;
  } catch (e) {
    report.error = `${e && e.stack ? e.stack : e}`;
  } finally {
    if (browser) await browser.close().catch(() => {});
    if (server) server.close();
  }
  process.stdout.write(JSON.stringify(report, null, 2) + "\n");
  process.exitCode = report.ok ? 0 : 1;
}

main();
