"use strict";
// The fxval report's behaviour: the summary matrix (sort, filter) and one viewer per case (swipe, flip,
// side by side; zoom and pan in step; exposure on the HDR data; FLIP map in false colour; pixel values
// under the cursor). Everything it reads is beside index.html: no network.
(function () {
  const LUT = JSON.parse(document.getElementById("fxval-lut").textContent); // 256 [r, g, b], as error.png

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

  // A view record as {w, h, channels, data: Float32Array} (the inverse of fxval.viewdata).
  async function decode(rec) {
    const img = new Image();
    img.src = rec.image;
    await img.decode();
    const c = document.createElement("canvas");
    c.width = img.naturalWidth; c.height = img.naturalHeight;
    const g = c.getContext("2d", { willReadFrequently: true });
    g.drawImage(img, 0, 0);
    const px = g.getImageData(0, 0, c.width, c.height).data;
    const w = rec.width, h = rec.height, n = w * h;
    if (rec.encoding === "rgbe") {
      const out = new Float32Array(n * 3);
      for (let i = 0; i < n; i++) {
        const e = px[4 * (n + i)];
        if (e === 0) continue;
        const f = POW2[e];
        out[3 * i] = (px[4 * i] + 0.5) * f;
        out[3 * i + 1] = (px[4 * i + 1] + 0.5) * f;
        out[3 * i + 2] = (px[4 * i + 2] + 0.5) * f;
      }
      return { w, h, channels: 3, data: out };
    }
    const out = new Float32Array(n);
    for (let i = 0; i < n; i++) out[i] = px[4 * i] / 255;
    return { w, h, channels: 1, data: out };
  }

  // fxval.compare.tonemap: scale by 2^exposure, clamp at 0, sRGB OETF, clamp to 1.
  function srgb(v) {
    if (!(v > 0)) return 0;
    const e = v <= 0.0031308 ? 12.92 * v : 1.055 * Math.pow(v, 1 / 2.4) - 0.055;
    return e >= 1 ? 255 : Math.round(e * 255);
  }

  function offscreen(w, h) {
    const c = document.createElement("canvas");
    c.width = w; c.height = h;
    return c;
  }

  function fmt(v) {
    if (v === 0) return "0";
    const a = Math.abs(v);
    return a >= 1e4 || a < 1e-3 ? v.toExponential(2) : v.toPrecision(4);
  }

  // ---- one viewer per case -----------------------------------------------------------------------------
  let activeViewer = null;
  const viewers = [];

  class Viewer {
    constructor(root) {
      this.root = root;
      this.paths = JSON.parse(root.dataset.images);
      this.exposure = parseFloat(root.dataset.exposure) || 0;
      this.mode = "swipe";
      this.flipShows = "reference";
      this.swipe = 0.5;
      this.errMax = 1;
      this.zoom = 1; // relative to "fit"
      this.cx = null; this.cy = null; // image point at the canvas centre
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
      const keys = ["reference", "realtime", "error", "mask"].filter((k) => this.paths[k]);
      Promise.all(keys.map((k) => load(this.paths[k]).then(decode)))
        .then((decoded) => {
          this.images = {};
          keys.forEach((k, i) => { this.images[k] = decoded[i]; });
          this.w = this.images.reference.w; this.h = this.images.reference.h;
          this.cx = this.w / 2; this.cy = this.h / 2;
          this.bind();
          this.tonemap(); this.colourError(); this.layout();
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
      const exp = this.q("input.exposure");
      exp.value = this.exposure;
      exp.addEventListener("input", () => { this.exposure = parseFloat(exp.value); this.tonemap(); this.paint(); });
      const sw = this.q("input.swipe");
      sw.addEventListener("input", () => { this.swipe = sw.value / 1000; this.paint(); });
      this.q("select.errmax").addEventListener("change", (ev) => { this.errMax = parseFloat(ev.target.value); this.colourError(); this.paint(); });
      const mask = this.q("input.mask");
      if (mask) mask.addEventListener("change", () => { this.tonemap(); this.paint(); });
      for (const c of Object.values(this.canvases)) this.bindCanvas(c);
      window.addEventListener("resize", () => this.layout());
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
      c.addEventListener("mousedown", (ev) => {
        ev.preventDefault();
        activeViewer = this;
        let last = [ev.clientX, ev.clientY];
        const onSplit = this.nearSplit(c, ev);  // grab the swipe line itself, or else pan
        const move = (e) => {
          if (onSplit) {
            this.swipe = Math.min(Math.max(this.canvasPoint(c, e)[0] / c.width, 0), 1);
            this.q("input.swipe").value = Math.round(this.swipe * 1000);
          } else {
            const s = this.scale();
            this.cx -= (e.clientX - last[0]) / s; this.cy -= (e.clientY - last[1]) / s;
          }
          last = [e.clientX, e.clientY];
          this.paint();
        };
        const up = () => { window.removeEventListener("mousemove", move); window.removeEventListener("mouseup", up); };
        window.addEventListener("mousemove", move);
        window.addEventListener("mouseup", up);
      });
      c.addEventListener("mousemove", (ev) => {
        c.style.cursor = this.nearSplit(c, ev) ? "col-resize" : "crosshair";
        this.readout(c, ev);
      });
      c.addEventListener("mouseleave", () => { this.hover = null; this.paint(); });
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

    // Canvas sizes: the stage's width shared by 2 canvases (swipe, flip) or 3 (side by side).
    layout() {
      const stage = this.q(".stage");
      const n = this.mode === "side" ? 3 : 2;
      const avail = Math.max(stage.clientWidth - 12 * (n - 1), 200);
      this.fit = Math.min(avail / n / this.w, 4);
      const cw = Math.round(this.w * this.fit), ch = Math.round(this.h * this.fit);
      for (const c of Object.values(this.canvases)) { c.width = cw; c.height = ch; }
      this.q("input.swipe").style.width = `${cw}px`;
      this.root.dataset.mode = this.mode;
      this.drawBar();
      this.paint();
    }

    tonemap() {
      const k = Math.pow(2, this.exposure);
      const maskOn = this.images.mask && this.q("input.mask") && this.q("input.mask").checked;
      this.toned = {};
      for (const key of ["reference", "realtime"]) {
        const im = this.images[key];
        const out = new ImageData(im.w, im.h);
        const d = out.data, src = im.data, n = im.w * im.h;
        for (let i = 0; i < n; i++) {
          const dim = maskOn && this.images.mask.data[i] < 0.5 ? 0.3 : 1;
          d[4 * i] = srgb(src[3 * i] * k) * dim;
          d[4 * i + 1] = srgb(src[3 * i + 1] * k) * dim;
          d[4 * i + 2] = srgb(src[3 * i + 2] * k) * dim;
          d[4 * i + 3] = 255;
        }
        const c = offscreen(im.w, im.h);
        c.getContext("2d").putImageData(out, 0, 0);
        this.toned[key] = c;
      }
      this.q("output.exposure-value").textContent = `${this.exposure >= 0 ? "+" : ""}${this.exposure.toFixed(2)} EV`;
    }

    colourError() {
      const im = this.images.error;
      const out = new ImageData(im.w, im.h);
      const d = out.data, n = im.w * im.h;
      for (let i = 0; i < n; i++) {
        const idx = Math.min(255, Math.max(0, Math.floor((im.data[i] / this.errMax) * 255.999)));
        d[4 * i] = LUT[idx][0]; d[4 * i + 1] = LUT[idx][1]; d[4 * i + 2] = LUT[idx][2]; d[4 * i + 3] = 255;
      }
      const c = offscreen(im.w, im.h);
      c.getContext("2d").putImageData(out, 0, 0);
      this.errorPicture = c;
      this.drawBar();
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

    draw(c, picture, clipFrom) {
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
      g.restore();
    }

    label(c, text, right) {
      const g = c.getContext("2d");
      g.setTransform(1, 0, 0, 1, 0, 0);
      g.font = "12px system-ui, sans-serif";
      const w = g.measureText(text).width + 8;
      const x = right ? c.width - w - 4 : 4;
      g.fillStyle = "rgba(0,0,0,0.6)";
      g.fillRect(x, 4, w, 17);
      g.fillStyle = "#fff";
      g.fillText(text, x + 4, 16);
    }

    paint() {
      if (!this.toned) return;
      const { main, reference, realtime, error } = this.canvases;
      if (this.mode === "side") {
        this.draw(reference, this.toned.reference); this.label(reference, "reference");
        this.draw(realtime, this.toned.realtime); this.label(realtime, "realtime");
      } else if (this.mode === "flip") {
        this.draw(main, this.toned[this.flipShows]); this.label(main, `${this.flipShows} (F flips)`);
      } else {
        const split = Math.round(this.swipe * main.width);
        this.draw(main, this.toned.reference);
        this.draw(main, this.toned.realtime, split);
        const g = main.getContext("2d");
        g.setTransform(1, 0, 0, 1, 0, 0);
        g.fillStyle = "#ffeb3b";
        g.fillRect(split - 1, 0, 2, main.height);
        this.label(main, "reference"); this.label(main, "realtime", true);
      }
      this.draw(error, this.errorPicture); this.label(error, "FLIP");
      for (const c of [main, reference, realtime, error]) this.marker(c);
      const z = this.q(".zoom-value");
      z.textContent = `${Math.round(this.scale() * 100)}%`;
      this.root.dataset.zoom = this.scale().toFixed(4);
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
      const rgb = (im) => `${fmt(im.data[3 * i])} ${fmt(im.data[3 * i + 1])} ${fmt(im.data[3 * i + 2])}`;
      let text = `x ${x} y ${y} | reference ${rgb(this.images.reference)} | realtime ${rgb(this.images.realtime)}`
        + ` | FLIP ${this.images.error.data[i].toFixed(3)}`;
      if (this.images.mask) text += this.images.mask.data[i] >= 0.5 ? " | in mask" : " | outside mask";
      out.textContent = text;
      out.dataset.x = x; out.dataset.y = y;
    }
  }

  function initViewers() {
    const all = Array.from(document.querySelectorAll(".viewer")).map((el) => new Viewer(el));
    if (!("IntersectionObserver" in window)) { all.forEach((v) => v.start()); return; }
    const io = new IntersectionObserver((entries) => {
      for (const e of entries) if (e.isIntersecting) { viewers.find((v) => v.root === e.target).start(); io.unobserve(e.target); }
    }, { rootMargin: "600px" });
    all.forEach((v) => io.observe(v.root));
    document.addEventListener("keydown", (ev) => {
      if (ev.target.matches && ev.target.matches("input[type=text], input[type=search], select, textarea")) return;
      if (ev.key !== "f" && ev.key !== "F") return;
      const v = activeViewer || all.find((w) => w.started && w.images);
      if (v && v.images) { v.toggleFlip(); ev.preventDefault(); }
    });
  }

  // ---- the summary matrix -----------------------------------------------------------------------------------
  function initMatrix() {
    for (const table of document.querySelectorAll("table.matrix")) {
      const body = table.tBodies[0];
      const heads = Array.from(table.tHead.rows[0].cells);
      heads.forEach((th, col) => {
        th.tabIndex = 0;
        const sort = () => {
          const asc = th.getAttribute("aria-sort") !== "ascending";
          heads.forEach((h) => h.removeAttribute("aria-sort"));
          th.setAttribute("aria-sort", asc ? "ascending" : "descending");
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
        th.addEventListener("click", sort);
        th.addEventListener("keydown", (ev) => { if (ev.key === "Enter" || ev.key === " ") { ev.preventDefault(); sort(); } });
      });
      const box = document.querySelector(`input.filter[data-table="${table.id}"]`);
      const failing = document.querySelector(`input.only-failing[data-table="${table.id}"]`);
      const count = document.querySelector(`.shown[data-table="${table.id}"]`);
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
      if (box) box.addEventListener("input", apply);
      if (failing) failing.addEventListener("change", apply);
      apply();
    }
  }

  initMatrix();
  initViewers();
})();
