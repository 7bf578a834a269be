"use strict";
// The fxval report's behaviour: the summary matrix (sort, filter, both kept in the page's URL) and one
// viewer per case, after tev: swipe, flip, side by side and the two-run view; zoom and pan in step;
// exposure and offset (E / Shift+E, O / Shift+O) and a tonemap on the linear data; error modes beside
// FLIP; a rectangle's statistics and histograms (Shift+drag); pixel values printed in the pixels when
// zoomed far in. Everything it reads is beside index.html: no network.
(function () {
  const LUT = JSON.parse(document.getElementById("fxval-lut").textContent); // 256 [r, g, b], as error.png
  const EXPOSURE_STEP = 0.5; // E / Shift+E: half stops, as tev
  const OFFSET_STEP = 0.1; // O / Shift+O, as tev
  const LABEL_SCALE = 40; // screen pixels per image pixel from which the values are printed in the pixels
  const BINS = 64;
  const ERROR_MODES = {
    flip: "FLIP",
    absolute: "|realtime - reference|",
    squared: "(realtime - reference)\u00b2",
    relative_absolute: "|realtime - reference| / (reference + 0.01)",
    relative_squared: "(realtime - reference)\u00b2 / (reference\u00b2 + 0.01)",
    signed: "realtime - reference (red +, blue \u2212)",
  };

  // ---- data scripts: data/NAME.view.js calls fxvalView(NAME, record) -------------------------------------
  const pending = {};
  function entry(name) {
    if (!pending[name]) {
      const e = { requested: false };
      e.promise = new Promise((resolve, reject) => { e.resolve = resolve; e.reject = reject; });
      pending[name] = e;
    }
    return pending[name];
  }
  window.fxvalView = function (name, record) { entry(name).resolve(record); };
  // A relative path as a URL: each segment encoded (spaces, '#', '%', non-ASCII), the slashes kept.
  function pathURL(path) { return path.split("/").map(encodeURIComponent).join("/"); }
  // `path` is the name the script registers its data under (as written, unencoded); only the URL is encoded.
  function load(path) {
    const e = entry(path);
    if (!e.requested) {
      e.requested = true;
      const s = document.createElement("script");
      s.src = pathURL(path);
      s.onerror = () => e.reject(new Error(`cannot load ${path}: is the report folder complete?`));
      document.head.appendChild(s);
    }
    return e.promise;
  }

  const POW2 = new Float64Array(256);
  for (let e = 0; e < 256; e++) POW2[e] = Math.pow(2, e - 136);
  const HALF = new Float32Array(65536); // IEEE half -> float, every bit pattern
  for (let h = 0; h < 65536; h++) {
    const e = (h >> 10) & 31, m = h & 1023;
    const v = e === 0 ? m * Math.pow(2, -24) : e === 31 ? (m ? NaN : Infinity) : (1 + m / 1024) * Math.pow(2, e - 15);
    HALF[h] = h & 0x8000 ? -v : v;
  }

  async function inflate(base64) {
    const bytes = Uint8Array.from(atob(base64), (c) => c.charCodeAt(0));
    const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
    return new Uint8Array(await new Response(stream).arrayBuffer());
  }

  // A view record as {w, h, channels, data: Float32Array} (the inverse of fxval.viewdata).
  async function decode(rec) {
    const w = rec.width, h = rec.height, n = w * h;
    if (rec.encoding === "half") {
      const bytes = await inflate(rec.data), count = n * rec.channels, bits = new Uint16Array(count);
      for (let i = 0; i < count; i++) bits[i] = bytes[i] | (bytes[count + i] << 8);
      // The "up" row filter: each row was stored minus the row above, modulo 2^16 (Uint16Array wraps).
      const row = w * rec.channels;
      if (rec.filter !== undefined && rec.filter !== "up") throw new Error(`unknown row filter ${rec.filter}`);
      if (rec.filter === "up") for (let i = row; i < count; i++) bits[i] += bits[i - row];
      const out = new Float32Array(count);
      for (let i = 0; i < count; i++) out[i] = HALF[bits[i]];
      return { w, h, channels: rec.channels, data: out };
    }
    const img = new Image();
    img.src = rec.image;
    await img.decode();
    const c = offscreen(img.naturalWidth, img.naturalHeight);
    const g = c.getContext("2d", { willReadFrequently: true });
    g.drawImage(img, 0, 0);
    const px = g.getImageData(0, 0, c.width, c.height).data;
    if (rec.encoding === "rgbe") {
      const out = new Float32Array(n * 3);
      for (let i = 0; i < n; i++) {
        const e = px[4 * (n + i)];
        if (e === 0) continue;
        const f = POW2[e];
        for (let k = 0; k < 3; k++) out[3 * i + k] = (px[4 * i + k] + 0.5) * f;
      }
      return { w, h, channels: 3, data: out };
    }
    const out = new Float32Array(n);
    for (let i = 0; i < n; i++) out[i] = px[4 * i] / 255;
    return { w, h, channels: 1, data: out };
  }

  // The display curves; "srgb" is fxval.compare.tonemap (clamp at 0, sRGB OETF, clamp to 1).
  const CURVES = {
    srgb: (v) => (v <= 0.0031308 ? 12.92 * v : 1.055 * Math.pow(v, 1 / 2.4) - 0.055),
    gamma: (v) => Math.pow(v, 1 / 2.2),
  };
  function byte(curve, v) {
    if (!(v > 0)) return 0;
    const e = curve(v);
    return e >= 1 ? 255 : Math.round(e * 255);
  }

  function offscreen(w, h) {
    const c = document.createElement("canvas");
    c.width = w; c.height = h;
    return c;
  }

  function fmt(v) {
    if (v === 0) return "0";
    if (!isFinite(v)) return String(v);
    const a = Math.abs(v);
    return a >= 1e4 || a < 1e-3 ? v.toExponential(2) : v.toPrecision(4);
  }

  // The error image of a mode, per channel, from the realtime and reference data.
  function errorImage(mode, rt, ref) {
    const n = ref.data.length, out = new Float32Array(n), t = rt.data, r = ref.data;
    const f = {
      absolute: (d) => Math.abs(d),
      squared: (d) => d * d,
      relative_absolute: (d, v) => Math.abs(d) / (v + 0.01),
      relative_squared: (d, v) => (d * d) / (v * v + 0.01),
      signed: (d) => d,
    }[mode];
    for (let i = 0; i < n; i++) out[i] = f(t[i] - r[i], r[i]);
    return { w: ref.w, h: ref.h, channels: ref.channels, data: out };
  }

  // Mean, min and max per channel and a histogram of every channel over a rectangle of an image.
  function statistics(im, sel) {
    const ch = im.channels, sum = new Array(ch).fill(0), min = new Array(ch).fill(Infinity);
    const max = new Array(ch).fill(-Infinity);
    for (let y = sel.y0; y < sel.y1; y++) {
      for (let x = sel.x0; x < sel.x1; x++) {
        for (let k = 0; k < ch; k++) {
          const v = im.data[(y * im.w + x) * ch + k];
          sum[k] += v; if (v < min[k]) min[k] = v; if (v > max[k]) max[k] = v;
        }
      }
    }
    const count = (sel.x1 - sel.x0) * (sel.y1 - sel.y0);
    const lo = Math.min(...min), hi = Math.max(...max);
    const counts = Array.from({ length: ch }, () => new Array(BINS).fill(0));
    const width = hi > lo ? (hi - lo) / BINS : 1;
    for (let y = sel.y0; y < sel.y1; y++) {
      for (let x = sel.x0; x < sel.x1; x++) {
        for (let k = 0; k < ch; k++) {
          const v = im.data[(y * im.w + x) * ch + k];
          counts[k][Math.min(BINS - 1, Math.max(0, Math.floor((v - lo) / width)))]++;
        }
      }
    }
    return { count, mean: sum.map((s) => s / count), min, max, lo, hi, counts };
  }

  // ---- one viewer per case -----------------------------------------------------------------------------
  let activeViewer = null;
  const viewers = [];

  class Viewer {
    constructor(root) {
      this.root = root;
      this.paths = JSON.parse(root.dataset.images);
      this.exposure = parseFloat(root.dataset.exposure) || 0;
      this.offset = 0;
      this.curve = "srgb";
      this.errorMode = "flip";
      this.mode = "swipe";
      this.flipShows = "reference";
      this.swipe = 0.5;
      this.errMax = 1;
      this.zoom = 1; // relative to "fit"
      this.cx = null; this.cy = null; // image point at the canvas centre
      this.selection = null;
      this.started = false;
      this.q = (sel) => root.querySelector(sel);
      this.canvases = {};
      for (const c of root.querySelectorAll("canvas[data-role]")) this.canvases[c.dataset.role] = c;
      viewers.push(this);
    }

    start() {
      if (this.started) return;
      this.started = true;
      this.root.dataset.state = "loading";
      const keys = ["reference", "realtime", "error", "mask", "old"].filter((k) => this.paths[k]);
      Promise.all(keys.map((k) => load(this.paths[k]).then(decode)))
        .then((decoded) => {
          this.images = {};
          keys.forEach((k, i) => { this.images[k] = decoded[i]; });
          this.w = this.images.reference.w; this.h = this.images.reference.h;
          this.cx = this.w / 2; this.cy = this.h / 2;
          this.bind();
          this.tonemap(); this.layout();
          this.root.dataset.state = "ready";
        })
        .catch((err) => {
          this.root.dataset.state = "error";
          this.q(".status").textContent = String(err.message || err);
        });
    }

    bind() {
      const r = this.root;
      r.addEventListener("mouseenter", () => { activeViewer = this; });
      r.addEventListener("focusin", () => { activeViewer = this; });
      for (const b of r.querySelectorAll("button[data-mode]")) b.addEventListener("click", () => this.setMode(b.dataset.mode));
      this.q("button.fit").addEventListener("click", () => { this.zoom = 1; this.cx = this.w / 2; this.cy = this.h / 2; this.paint(); });
      this.q("button.one").addEventListener("click", () => { this.zoom = 1 / this.fit; this.paint(); });
      const exp = this.q("input.exposure"), off = this.q("input.offset");
      exp.addEventListener("input", () => this.setDisplay({ exposure: parseFloat(exp.value) }));
      off.addEventListener("input", () => this.setDisplay({ offset: parseFloat(off.value) }));
      this.q("select.tonemap").addEventListener("change", (ev) => this.setDisplay({ curve: ev.target.value }));
      this.q("select.error-mode").addEventListener("change", (ev) => this.setDisplay({ errorMode: ev.target.value }));
      const sw = this.q("input.swipe");
      sw.addEventListener("input", () => { this.swipe = sw.value / 1000; this.paint(); });
      this.q("select.errmax").addEventListener("change", (ev) => this.setDisplay({ errMax: parseFloat(ev.target.value) }));
      const mask = this.q("input.mask");
      if (mask) mask.addEventListener("change", () => this.setDisplay({}));
      this.q("button.clear-selection").addEventListener("click", () => this.select(null));
      for (const c of Object.values(this.canvases)) this.bindCanvas(c);
      window.addEventListener("resize", () => this.layout());
    }

    // Exposure, offset, curve, error mode, FLIP scale: any of them changed, the pictures made again.
    setDisplay(change) {
      Object.assign(this, change);
      this.exposure = Math.min(Math.max(this.exposure, -10), 10);
      this.offset = Math.min(Math.max(Math.round(this.offset * 1000) / 1000, -1), 1);
      this.q("input.exposure").value = this.exposure;
      this.q("input.offset").value = this.offset;
      this.q("select.error-mode").value = this.errorMode;
      this.tonemap(); this.paint();
      if (this.selection) this.showStatistics();
    }

    bindCanvas(c) {
      c.addEventListener("wheel", (ev) => {
        ev.preventDefault();
        const factor = Math.pow(1.25, -Math.sign(ev.deltaY));
        const [mx, my] = this.canvasPoint(c, ev);
        const [ix, iy] = this.toImage(mx, my);
        this.zoom = Math.min(Math.max(this.zoom * factor, 0.25), 64 / this.fit);
        const s = this.scale();
        this.cx = ix - (mx - c.width / 2) / s;
        this.cy = iy - (my - c.height / 2) / s;
        this.paint();
        this.readout(c, ev);
      }, { passive: false });
      c.addEventListener("mousedown", (ev) => this.drag(c, ev));
      c.addEventListener("mousemove", (ev) => {
        c.style.cursor = this.nearSplit(c, ev) ? "col-resize" : "crosshair";
        this.readout(c, ev);
      });
      c.addEventListener("mouseleave", () => { this.hover = null; this.paint(); });
    }

    // A drag pans, moves the swipe line when it starts on it, or with Shift draws the statistics' rectangle.
    drag(c, ev) {
      ev.preventDefault();
      activeViewer = this;
      let last = [ev.clientX, ev.clientY];
      const start = this.toImage(...this.canvasPoint(c, ev));
      const onSplit = this.nearSplit(c, ev), selecting = ev.shiftKey;
      const move = (e) => {
        if (selecting) {
          this.select(this.rectangle(start, this.toImage(...this.canvasPoint(c, e))), false);
        } else if (onSplit) {
          this.swipe = Math.min(Math.max(this.canvasPoint(c, e)[0] / c.width, 0), 1);
          this.q("input.swipe").value = Math.round(this.swipe * 1000);
        } else {
          const s = this.scale();
          this.cx -= (e.clientX - last[0]) / s; this.cy -= (e.clientY - last[1]) / s;
        }
        last = [e.clientX, e.clientY];
        this.paint();
      };
      const up = () => {
        window.removeEventListener("mousemove", move); window.removeEventListener("mouseup", up);
        if (selecting && this.selection) this.showStatistics();
      };
      window.addEventListener("mousemove", move);
      window.addEventListener("mouseup", up);
    }

    // The pixels between two image points, both corners' pixels included, clipped to the image.
    rectangle(a, b) {
      const clip = (v, n) => Math.min(Math.max(v, 0), n);
      const x0 = clip(Math.floor(Math.min(a[0], b[0])), this.w), x1 = clip(Math.floor(Math.max(a[0], b[0])) + 1, this.w);
      const y0 = clip(Math.floor(Math.min(a[1], b[1])), this.h), y1 = clip(Math.floor(Math.max(a[1], b[1])) + 1, this.h);
      return x1 > x0 && y1 > y0 ? { x0, y0, x1, y1 } : null;
    }

    select(sel, show = true) {
      this.selection = sel;
      this.paint();
      if (!sel) { this.q(".statistics").hidden = true; return; }
      if (show) this.showStatistics();
    }

    // The rectangle's mean, min and max per channel and a histogram, of each image, as the pictures show them.
    showStatistics() {
      const sel = this.selection, box = this.q(".statistics");
      box.hidden = false;
      Object.assign(box.dataset, sel);
      box.querySelector(".selection-size").textContent =
        `x ${sel.x0}\u2013${sel.x1 - 1}, y ${sel.y0}\u2013${sel.y1 - 1}: ${(sel.x1 - sel.x0) * (sel.y1 - sel.y0)} pixels`;
      const body = box.querySelector("tbody");
      body.textContent = "";
      const named = [["reference", this.images.reference], ["realtime", this.images.realtime],
        [ERROR_MODES[this.errorMode], this.errorValues()]];
      if (this.images.old) named.push(["old realtime", this.images.old]);
      for (const [name, im] of named) body.appendChild(this.statisticsRow(name, im, sel));
    }

    statisticsRow(name, im, sel) {
      const st = statistics(im, sel), row = document.createElement("tr");
      row.dataset.image = name;
      row.dataset.mean = JSON.stringify(st.mean); row.dataset.min = JSON.stringify(st.min);
      row.dataset.max = JSON.stringify(st.max);
      for (const text of [name, st.mean.map(fmt).join(" "), st.min.map(fmt).join(" "), st.max.map(fmt).join(" ")]) {
        const td = document.createElement("td"); td.textContent = text; row.appendChild(td);
      }
      const td = document.createElement("td"), hist = document.createElement("canvas");
      hist.className = "histogram"; hist.width = 192; hist.height = 40;
      hist.dataset.counts = JSON.stringify(st.counts); hist.dataset.range = JSON.stringify([st.lo, st.hi]);
      const g = hist.getContext("2d"), colours = st.counts.length === 3 ? ["#e53935", "#43a047", "#1e88e5"] : ["#555"];
      const peak = Math.max(1, ...st.counts.flat());
      st.counts.forEach((counts, k) => {
        g.strokeStyle = colours[k]; g.beginPath();
        counts.forEach((n, b) => { const x = (b + 0.5) * hist.width / BINS, y = hist.height - 1 - n / peak * (hist.height - 2); b ? g.lineTo(x, y) : g.moveTo(x, y); });
        g.stroke();
      });
      const range = document.createElement("div"); range.className = "floor";
      range.textContent = `${fmt(st.lo)} \u2026 ${fmt(st.hi)}`;
      td.append(hist, range); row.appendChild(td);
      return row;
    }

    nearSplit(c, ev) {
      return this.mode === "swipe" && c === this.canvases.main
        && Math.abs(this.canvasPoint(c, ev)[0] - this.swipe * c.width) <= 6;
    }

    canvasPoint(c, ev) {
      const rect = c.getBoundingClientRect();
      return [(ev.clientX - rect.left) * c.width / rect.width, (ev.clientY - rect.top) * c.height / rect.height];
    }
    scale() { return this.fit * this.zoom; }
    origin(c) { const s = this.scale(); return [c.width / 2 - this.cx * s, c.height / 2 - this.cy * s]; }
    toImage(mx, my) {
      const s = this.scale();
      return [this.cx + (mx - this.canvases.error.width / 2) / s, this.cy + (my - this.canvases.error.height / 2) / s];
    }

    setMode(mode) {
      this.mode = mode;
      this.root.dataset.mode = mode;
      for (const b of this.root.querySelectorAll("button[data-mode]")) b.setAttribute("aria-pressed", String(b.dataset.mode === mode));
      this.layout();
    }

    toggleFlip() {
      if (this.mode !== "flip") { this.setMode("flip"); return; }
      this.flipShows = this.flipShows === "reference" ? "realtime" : "reference";
      this.paint();
    }

    // Canvas sizes: the stage's width shared by 2 canvases (swipe, flip), 3 (side by side) or 4 (two runs).
    layout() {
      const stage = this.q(".stage");
      const n = { side: 3, runs: 4 }[this.mode] || 2;
      const avail = Math.max(stage.clientWidth - 12 * (n - 1), 200);
      this.fit = Math.min(avail / n / this.w, 4);
      const cw = Math.round(this.w * this.fit), ch = Math.round(this.h * this.fit);
      for (const c of Object.values(this.canvases)) { c.width = cw; c.height = ch; }
      this.q("input.swipe").style.width = `${cw}px`;
      this.root.dataset.mode = this.mode;
      this.drawBar();
      this.paint();
    }

    // The error mode's values: the FLIP map, or a difference of the realtime and reference data.
    errorValues() {
      if (this.errorMode === "flip") return this.images.error;
      if (!this.errorCache || this.errorCache.mode !== this.errorMode) {
        this.errorCache = { mode: this.errorMode, image: errorImage(this.errorMode, this.images.realtime, this.images.reference) };
      }
      return this.errorCache.image;
    }

    // Linear values as a picture: value * 2^exposure + offset through the curve, or false colour.
    picture(im, dimmed) {
      const k = Math.pow(2, this.exposure), o = this.offset, ch = im.channels, n = im.w * im.h;
      const out = new ImageData(im.w, im.h), d = out.data, src = im.data, curve = CURVES[this.curve];
      for (let i = 0; i < n; i++) {
        const dim = dimmed && dimmed[i] < 0.5 ? 0.3 : 1;
        if (this.curve === "false") {
          let v = 0;
          for (let c = 0; c < ch; c++) v += src[ch * i + c];
          const rgb = LUT[Math.min(255, Math.max(0, Math.floor((v / ch * k + o) * 255.999)))] || LUT[0];
          for (let c = 0; c < 3; c++) d[4 * i + c] = rgb[c] * dim;
        } else {
          for (let c = 0; c < 3; c++) d[4 * i + c] = byte(curve, src[ch * i + (ch === 3 ? c : 0)] * k + o) * dim;
        }
        d[4 * i + 3] = 255;
      }
      return out;
    }

    // A signed difference: its channels' mean, positive (realtime brighter) in red, negative in blue.
    signedPicture(im) {
      const k = Math.pow(2, this.exposure), o = this.offset, n = im.w * im.h;
      const out = new ImageData(im.w, im.h), d = out.data, curve = CURVES[this.curve] || CURVES.srgb;
      for (let i = 0; i < n; i++) {
        const s = (im.data[3 * i] + im.data[3 * i + 1] + im.data[3 * i + 2]) / 3;
        const v = byte(curve, Math.abs(s) * k + o);
        d[4 * i] = s > 0 ? v : 0; d[4 * i + 1] = Math.round(v * 0.3); d[4 * i + 2] = s < 0 ? v : 0;
        d[4 * i + 3] = 255;
      }
      return out;
    }

    flipPicture(im) {
      const out = new ImageData(im.w, im.h), d = out.data, n = im.w * im.h;
      for (let i = 0; i < n; i++) {
        const rgb = LUT[Math.min(255, Math.max(0, Math.floor((im.data[i] / this.errMax) * 255.999)))] || LUT[0];
        d[4 * i] = rgb[0]; d[4 * i + 1] = rgb[1]; d[4 * i + 2] = rgb[2]; d[4 * i + 3] = 255;
      }
      return out;
    }

    tonemap() {
      const maskOn = this.images.mask && this.q("input.mask") && this.q("input.mask").checked;
      const dimmed = maskOn ? this.images.mask.data : null;
      this.toned = {};
      for (const key of ["reference", "realtime", "old"]) {
        if (this.images[key]) this.toned[key] = this.canvasOf(this.picture(this.images[key], dimmed));
      }
      const mode = this.errorMode, values = this.errorValues();
      this.toned.error = this.canvasOf(mode === "flip" ? this.flipPicture(values)
        : mode === "signed" ? this.signedPicture(values) : this.picture(values, null));
      this.root.dataset.errorMode = mode;
      const sign = this.exposure >= 0 ? "+" : "";
      this.q("output.exposure-value").textContent = `${sign}${this.exposure.toFixed(2)} EV`;
      this.q("output.offset-value").textContent = `${this.offset >= 0 ? "+" : ""}${this.offset.toFixed(2)}`;
      this.q(".scale").hidden = mode !== "flip";
      this.drawBar();
    }

    canvasOf(imageData) {
      const c = offscreen(imageData.width, imageData.height);
      c.getContext("2d").putImageData(imageData, 0, 0);
      return c;
    }

    drawBar() {
      const bar = this.q("canvas.bar");
      if (!bar) return;
      const g = bar.getContext("2d");
      for (let x = 0; x < bar.width; x++) {
        const [r, gg, b] = LUT[Math.floor((x / (bar.width - 1)) * 255)];
        g.fillStyle = `rgb(${r},${gg},${b})`;
        g.fillRect(x, 0, 1, bar.height);
      }
      this.q(".bar-mid").textContent = String(+(this.errMax / 2).toPrecision(3));
      this.q(".bar-max").textContent = String(+this.errMax.toPrecision(3));
    }

    draw(c, picture, values, clipFrom) {
      const g = c.getContext("2d");
      g.setTransform(1, 0, 0, 1, 0, 0);
      g.save();
      if (clipFrom !== undefined) { g.beginPath(); g.rect(clipFrom, 0, c.width - clipFrom, c.height); g.clip(); }
      g.fillStyle = "#3a3a3a";
      g.fillRect(0, 0, c.width, c.height);
      const s = this.scale(), [tx, ty] = this.origin(c);
      g.imageSmoothingEnabled = s < 1;
      g.setTransform(s, 0, 0, s, tx, ty);
      g.drawImage(picture, 0, 0);
      g.setTransform(1, 0, 0, 1, 0, 0);
      if (s >= LABEL_SCALE) this.printValues(c, g, values, clipFrom || 0);
      g.restore();
    }

    // Zoomed far in, each visible pixel's values written in it (one line per channel), as tev does.
    printValues(c, g, im, fromX) {
      const s = this.scale(), [tx, ty] = this.origin(c), ch = im.channels;
      const x0 = Math.max(0, Math.floor((fromX - tx) / s)), x1 = Math.min(this.w, Math.ceil((c.width - tx) / s));
      const y0 = Math.max(0, Math.floor(-ty / s)), y1 = Math.min(this.h, Math.ceil((c.height - ty) / s));
      const size = Math.max(8, Math.min(12, Math.floor(s / 4.2)));
      g.font = `${size}px ui-monospace, Menlo, Consolas, monospace`;
      g.textAlign = "center"; g.textBaseline = "middle"; g.lineWidth = 3;
      g.strokeStyle = "rgba(0,0,0,0.85)"; g.fillStyle = "#fff";
      let count = 0;
      for (let y = y0; y < y1; y++) {
        for (let x = x0; x < x1; x++) {
          for (let k = 0; k < ch; k++) {
            const text = fmt(im.data[(y * this.w + x) * ch + k]);
            const px = tx + (x + 0.5) * s, py = ty + (y + 0.5) * s + (k - (ch - 1) / 2) * size * 1.15;
            g.strokeText(text, px, py); g.fillText(text, px, py);
          }
          count++;
        }
      }
      c.dataset.labelled = count;
    }

    label(c, text, right) {
      const g = c.getContext("2d");
      g.setTransform(1, 0, 0, 1, 0, 0);
      g.font = "12px system-ui, sans-serif";
      g.textAlign = "left"; g.textBaseline = "alphabetic";
      const w = g.measureText(text).width + 8;
      const x = right ? c.width - w - 4 : 4;
      g.fillStyle = "rgba(0,0,0,0.6)";
      g.fillRect(x, 4, w, 17);
      g.fillStyle = "#fff";
      g.fillText(text, x + 4, 16);
    }

    paint() {
      if (!this.toned) return;
      const { main, reference, realtime, error, old } = this.canvases;
      for (const c of Object.values(this.canvases)) c.dataset.labelled = 0;
      const im = this.images, t = this.toned;
      if (this.mode === "side" || this.mode === "runs") {
        this.draw(reference, t.reference, im.reference); this.label(reference, "reference");
        this.draw(realtime, t.realtime, im.realtime); this.label(realtime, this.mode === "runs" ? "realtime, this run" : "realtime");
        if (this.mode === "runs" && old && t.old) { this.draw(old, t.old, im.old); this.label(old, "realtime, OLD run"); }
      } else if (this.mode === "flip") {
        this.draw(main, t[this.flipShows], im[this.flipShows]); this.label(main, `${this.flipShows} (F flips)`);
      } else {
        const split = Math.round(this.swipe * main.width);
        this.draw(main, t.reference, im.reference);
        this.draw(main, t.realtime, im.realtime, split);
        const g = main.getContext("2d");
        g.setTransform(1, 0, 0, 1, 0, 0);
        g.fillStyle = "#ffeb3b";
        g.fillRect(split - 1, 0, 2, main.height);
        this.label(main, "reference"); this.label(main, "realtime", true);
      }
      this.draw(error, t.error, this.errorValues()); this.label(error, this.errorMode === "flip" ? "FLIP" : this.errorMode.replace("_", " "));
      for (const c of Object.values(this.canvases)) { this.marker(c); this.outline(c); }
      const z = this.q(".zoom-value");
      z.textContent = `${Math.round(this.scale() * 100)}%`;
      this.root.dataset.zoom = this.scale().toFixed(4);
    }

    // The statistics' rectangle, drawn in every image.
    outline(c) {
      if (!this.selection) return;
      const s = this.scale(), [tx, ty] = this.origin(c), r = this.selection, g = c.getContext("2d");
      g.setTransform(1, 0, 0, 1, 0, 0);
      g.setLineDash([4, 3]); g.lineWidth = 1; g.strokeStyle = "#ff4081";
      g.strokeRect(Math.round(tx + r.x0 * s) + 0.5, Math.round(ty + r.y0 * s) + 0.5, (r.x1 - r.x0) * s - 1, (r.y1 - r.y0) * s - 1);
      g.setLineDash([]);
    }

    // The pixel under the pointer, marked in every image (the readout lists its values in each).
    marker(c) {
      if (!this.hover) return;
      const s = this.scale(), [tx, ty] = this.origin(c);
      // On a canvas pixel's centre, so that 1-pixel lines are crisp, not blended over two pixels.
      const x = Math.floor(tx + (this.hover[0] + 0.5) * s) + 0.5, y = Math.floor(ty + (this.hover[1] + 0.5) * s) + 0.5;
      const r = Math.round(Math.max(s / 2, 2)), arm = 7;
      const g = c.getContext("2d");
      g.setTransform(1, 0, 0, 1, 0, 0);
      for (const [style, width] of [["rgba(0,0,0,0.8)", 3], ["#00e5ff", 1]]) {
        g.strokeStyle = style; g.lineWidth = width;
        g.beginPath();
        g.moveTo(x - r - arm, y); g.lineTo(x - r, y); g.moveTo(x + r, y); g.lineTo(x + r + arm, y);
        g.moveTo(x, y - r - arm); g.lineTo(x, y - r); g.moveTo(x, y + r); g.lineTo(x, y + r + arm);
        g.stroke();
      }
    }

    readout(c, ev) {
      const [mx, my] = this.canvasPoint(c, ev);
      const [fx, fy] = this.toImage(mx, my);
      const x = Math.floor(fx), y = Math.floor(fy);
      const out = this.q(".readout");
      if (x < 0 || y < 0 || x >= this.w || y >= this.h) {
        out.textContent = "outside the image";
        if (this.hover) { this.hover = null; this.paint(); }
        return;
      }
      const i = y * this.w + x;
      if (!this.hover || this.hover[0] !== x || this.hover[1] !== y) { this.hover = [x, y]; this.paint(); }
      const values = (im) => Array.from(im.data.subarray(im.channels * i, im.channels * (i + 1)), fmt).join(" ");
      let text = `x ${x} y ${y} | reference ${values(this.images.reference)} | realtime ${values(this.images.realtime)}`
        + ` | FLIP ${this.images.error.data[i].toFixed(3)}`;
      if (this.errorMode !== "flip") text += ` | ${this.errorMode.replace("_", " ")} ${values(this.errorValues())}`;
      if (this.images.old) text += ` | old realtime ${values(this.images.old)}`;
      if (this.images.mask) text += this.images.mask.data[i] >= 0.5 ? " | in mask" : " | outside mask";
      out.textContent = text;
      out.dataset.x = x; out.dataset.y = y;
    }
  }

  // The keys of the active viewer: F flips, E / Shift+E exposure, O / Shift+O offset, R resets, Esc clears.
  function onKey(ev, all) {
    if (ev.target.matches && ev.target.matches("input[type=text], input[type=search], select, textarea")) return;
    if (ev.ctrlKey || ev.metaKey || ev.altKey) return;
    const v = activeViewer || all.find((w) => w.started && w.images);
    if (!v || !v.images) return;
    const key = ev.key.toLowerCase(), sign = ev.shiftKey ? -1 : 1;
    if (key === "f") v.toggleFlip();
    else if (key === "e") v.setDisplay({ exposure: v.exposure + sign * EXPOSURE_STEP });
    else if (key === "o") v.setDisplay({ offset: v.offset + sign * OFFSET_STEP });
    else if (key === "r") v.setDisplay({ exposure: parseFloat(v.root.dataset.exposure) || 0, offset: 0 });
    else if (key === "escape") v.select(null);
    else return;
    ev.preventDefault();
  }

  function initViewers() {
    const all = Array.from(document.querySelectorAll(".viewer")).map((el) => new Viewer(el));
    document.addEventListener("keydown", (ev) => onKey(ev, all));
    if (!("IntersectionObserver" in window)) { all.forEach((v) => v.start()); return; }
    const io = new IntersectionObserver((entries) => {
      for (const e of entries) if (e.isIntersecting) { viewers.find((v) => v.root === e.target).start(); io.unobserve(e.target); }
    }, { rootMargin: "600px" });
    all.forEach((v) => io.observe(v.root));
  }

  // ---- collapsed cases: a link to one (#CASE) opens it ------------------------------------------------------
  function reveal() {
    const id = decodeURIComponent(location.hash.slice(1));
    const target = id && document.getElementById(id);
    if (!target) return;
    for (let el = target; el; el = el.parentElement) if (el.tagName === "DETAILS") el.open = true;
    const details = target.querySelector(":scope > details");
    if (details) details.open = true;
    target.scrollIntoView();
  }

  // ---- the summary matrix: sort and filter, kept in the URL's query (?q=...&failing=1&sort=flip&order=desc) --
  function initMatrix() {
    for (const table of document.querySelectorAll("table.matrix")) {
      const body = table.tBodies[0];
      const heads = Array.from(table.tHead.rows[0].cells);
      const box = document.querySelector(`input.filter[data-table="${table.id}"]`);
      const failing = document.querySelector(`input.only-failing[data-table="${table.id}"]`);
      const count = document.querySelector(`.shown[data-table="${table.id}"]`);
      let sorted = null; // [column name, "asc" | "desc"]
      const remember = () => {
        const params = new URLSearchParams(location.search);
        const set = (k, v) => (v ? params.set(k, v) : params.delete(k));
        set("q", box ? box.value.trim() : ""); set("failing", failing && failing.checked ? "1" : "");
        set("sort", sorted ? sorted[0] : ""); set("order", sorted ? sorted[1] : "");
        const query = params.toString();
        history.replaceState(null, "", `${location.pathname}${query ? "?" + query : ""}${location.hash}`);
      };
      const sortBy = (col, asc) => {
        const th = heads[col];
        heads.forEach((h) => h.removeAttribute("aria-sort"));
        th.setAttribute("aria-sort", asc ? "ascending" : "descending");
        sorted = [th.textContent.trim(), asc ? "asc" : "desc"];
        // Numeric cells carry data-v (a number; empty when missing, sorted last); others sort as text.
        const key = (row) => {
          const cell = row.cells[col];
          if (cell.dataset.v === undefined) return cell.textContent.trim().toLowerCase();
          const num = parseFloat(cell.dataset.v);
          return isNaN(num) ? (asc ? Infinity : -Infinity) : num;
        };
        const rows = Array.from(body.rows);
        rows.sort((a, b) => {
          const ka = key(a), kb = key(b);
          const c = typeof ka === "number" && typeof kb === "number" ? ka - kb : String(ka).localeCompare(String(kb));
          return asc ? c : -c;
        });
        rows.forEach((r) => body.appendChild(r));
      };
      heads.forEach((th, col) => {
        th.tabIndex = 0;
        const sort = () => { sortBy(col, th.getAttribute("aria-sort") !== "ascending"); remember(); };
        th.addEventListener("click", sort);
        th.addEventListener("keydown", (ev) => { if (ev.key === "Enter" || ev.key === " ") { ev.preventDefault(); sort(); } });
      });
      const apply = () => {
        const tokens = (box ? box.value : "").toLowerCase().split(/\s+/).filter(Boolean);
        let shown = 0;
        for (const row of body.rows) {
          const text = row.textContent.toLowerCase();
          const hide = !tokens.every((t) => text.includes(t)) || (failing && failing.checked && row.dataset.passed === "true");
          row.hidden = hide;
          if (!hide) shown++;
        }
        if (count) count.textContent = `${shown} of ${body.rows.length} cases shown`;
      };
      const params = new URLSearchParams(location.search); // a link restores what its sender saw
      if (box && params.has("q")) box.value = params.get("q");
      if (failing) failing.checked = params.get("failing") === "1";
      const col = heads.findIndex((h) => h.textContent.trim() === params.get("sort"));
      if (col >= 0) sortBy(col, params.get("order") !== "desc");
      if (box) box.addEventListener("input", () => { apply(); remember(); });
      if (failing) failing.addEventListener("change", () => { apply(); remember(); });
      apply();
    }
  }

  initMatrix();
  initViewers();
  window.addEventListener("hashchange", reveal);
  reveal();
})();
