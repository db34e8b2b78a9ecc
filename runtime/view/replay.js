"use strict";
(function () {
  const D = JSON.parse(document.getElementById("trace-data").textContent);
  const M = D.meta, A = D.arena, S = D.style;
  const F = D.frames, N = M.robots, L = M.labels.length, NS = M.states.length;

  function bytes(b64) {
    const s = atob(b64), out = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
    return out;
  }
  const posBuf = bytes(D.pos).buffer;
  const POS = D.pos_type === "i4" ? new Int32Array(posBuf) : new Int16Array(posBuf);
  const HEAD = bytes(D.heading), STATE = bytes(D.state), LED = bytes(D.led);
  const TICKS = new Int32Array(bytes(D.ticks).buffer), RECS = new Int32Array(bytes(D.records).buffer);
  const FIRED = new Int32Array(bytes(D.fired_cum).buffer);
  const DEAD = 255;
  // items (absent from traces without them): per frame positions (mm) and holders
  const I = D.items, IM = I ? I.count : 0, IK = I ? I.kinds.length : 0;
  const IPOS = I ? (D.pos_type === "i4" ? new Int32Array(bytes(I.pos).buffer) : new Int16Array(bytes(I.pos).buffer)) : null;
  const IHOLD = I ? new Int32Array(bytes(I.holder).buffer) : null;
  const IDELIV = I ? new Int32Array(bytes(I.delivered).buffer) : null;
  const IKIND = I ? (I.kind_type === "u2" ? new Uint16Array(bytes(I.kind).buffer) : bytes(I.kind)) : null;
  const MX = D.metrics, MK = MX ? MX.names.length : 0;
  const MVAL = MX ? new Float64Array(bytes(MX.values).buffer) : null;

  // ---------------------------------------------------------------- layout
  const canvas = document.getElementById("view");
  const ctx = canvas.getContext("2d");
  const BAND = 30, MARGIN = 14;
  let scale = 100, dpr = 1, cssW = 0, cssH = 0, bg = null;

  function fitScale() {
    const aside = document.querySelector("aside");
    const availW = Math.max(300, window.innerWidth - 28 - 12 - Math.max(220, Math.min(320, aside.offsetWidth || 240)));
    const head = document.querySelector("header").offsetHeight;
    const availH = Math.max(200, window.innerHeight - head - 50);
    const s = Math.min((availW - 2 * MARGIN) / A.width, (availH - 2 * MARGIN - BAND) / A.height);
    return Math.max(30, Math.min(260, Math.floor(s)));
  }
  function X(x) { return (MARGIN + x * scale) * dpr; }
  function Y(y) { return (BAND + MARGIN + (A.height - y) * scale) * dpr; }

  function resize() {
    scale = fitScale();
    dpr = window.devicePixelRatio || 1;
    cssW = Math.round(A.width * scale + 2 * MARGIN);
    cssH = Math.round(A.height * scale + 2 * MARGIN + BAND);
    canvas.style.width = cssW + "px"; canvas.style.height = cssH + "px";
    canvas.width = Math.round(cssW * dpr); canvas.height = Math.round(cssH * dpr);
    document.getElementById("controls").style.width = cssW + "px";
    bg = drawBackground();
    draw();
  }

  function poly(c, pts) {
    c.beginPath();
    pts.forEach((p, i) => (i ? c.lineTo(X(p[0]), Y(p[1])) : c.moveTo(X(p[0]), Y(p[1]))));
    c.closePath();
  }
  function disc(c, x, y, r, fill, stroke, lw) {
    c.beginPath(); c.arc(x, y, r, 0, 2 * Math.PI);
    if (fill) { c.fillStyle = fill; c.fill(); }
    if (stroke) { c.strokeStyle = stroke; c.lineWidth = lw || dpr; c.stroke(); }
  }
  function drawBackground() {
    const off = document.createElement("canvas");
    off.width = canvas.width; off.height = canvas.height;
    const c = off.getContext("2d");
    c.fillStyle = S.outside; c.fillRect(0, 0, off.width, off.height);
    const box = [[0, 0], [A.width, 0], [A.width, A.height], [0, A.height]];
    poly(c, box); c.fillStyle = S.floor; c.fill();
    if (A.nest) { poly(c, A.nest); c.fillStyle = S.nest; c.fill(); }
    for (const p of A.floor || []) { poly(c, p.pts); c.fillStyle = p.fill; c.fill(); }
    poly(c, A.start); c.setLineDash([6 * dpr, 5 * dpr]); c.strokeStyle = S.start_edge;
    c.lineWidth = 1.5 * dpr; c.stroke(); c.setLineDash([]);
    for (const o of A.obstacles) {
      poly(c, o); c.fillStyle = S.obstacle; c.fill(); c.strokeStyle = S.obstacle_edge;
      c.lineWidth = dpr; c.stroke();
    }
    poly(c, box); c.strokeStyle = S.wall; c.lineWidth = Math.max(2, scale / 30) * dpr; c.stroke();
    drawLandmarks(c);
    return off;
  }
  function drawLandmarks(c) {
    for (const l of A.lights || (A.light ? [A.light] : [])) {
      disc(c, X(l[0]), Y(l[1]), Math.max(3, 0.08 * scale) * dpr, S.light, S.light_edge,
           Math.max(1, scale / 80) * dpr);
    }
    if (A.goal) {
      disc(c, X(A.goal[0]), Y(A.goal[1]), 0.30 * scale * dpr, null, "#ffbedc", dpr);
      disc(c, X(A.goal[0]), Y(A.goal[1]), Math.max(3, 0.09 * scale) * dpr, S.goal, null);
    }
  }
  function drawItems(f, carried) {
    for (let j = 0; j < IM; j++) {
      const h = IHOLD[f * IM + j];
      if (carried ? h < 0 : h !== -1) continue;
      const k = I.kinds[IKIND[j]], o = (f * IM + j) * 2;
      let r = k.radius * scale * dpr;
      if (carried) r = Math.min(r, 0.45 * S.robot_radius * scale * dpr);
      disc(ctx, X(IPOS[o] / 1000), Y(IPOS[o + 1] / 1000), Math.max(2 * dpr, r), k.fill, "#ffffff", dpr);
    }
  }

  // ---------------------------------------------------------------- drawing a frame
  let frame = 0, playing = false, speed = 1;
  function px(f, i) {
    const o = (f * N + i) * 2;
    return [X(POS[o] / 1000), Y(POS[o + 1] / 1000)];
  }
  function drawRobot(f, i) {
    const k = f * N + i, led = LED[k];
    const [x, y] = px(f, i);
    const r = S.robot_radius * scale * dpr;
    if (led === DEAD) {
      disc(ctx, x, y, r, S.dead, S.dead_mark, dpr);
      const q = r * 0.55;
      ctx.beginPath(); ctx.moveTo(x - q, y - q); ctx.lineTo(x + q, y + q);
      ctx.moveTo(x - q, y + q); ctx.lineTo(x + q, y - q);
      ctx.strokeStyle = S.dead_mark; ctx.lineWidth = Math.max(1, r / 5); ctx.stroke();
      return;
    }
    const st = S.leds[led] || S.leds[0];
    if (st.ring && !st.dashed) {
      disc(ctx, x, y, r, st.ring, S.edge, dpr);
      disc(ctx, x, y, r * 0.6, st.fill, null);
    } else {
      disc(ctx, x, y, r, st.fill, S.edge, dpr);
      if (st.ring) {               // dashed rim
        ctx.beginPath(); ctx.arc(x, y, r * 0.84, 0, 2 * Math.PI);
        ctx.setLineDash([r * 0.5, r * 0.5]); ctx.strokeStyle = st.ring;
        ctx.lineWidth = r * 0.26; ctx.stroke(); ctx.setLineDash([]);
      }
    }
    const h = HEAD[k] / 256 * 2 * Math.PI, ux = Math.cos(h), uy = -Math.sin(h);
    const fill = st.fill, dark = parseInt(fill.slice(1, 3), 16) + parseInt(fill.slice(3, 5), 16) + parseInt(fill.slice(5, 7), 16) < 300;
    ctx.beginPath(); ctx.moveTo(x + 0.45 * r * ux, y + 0.45 * r * uy);
    ctx.lineTo(x + 0.95 * r * ux, y + 0.95 * r * uy);
    ctx.strokeStyle = dark ? "#ebebeb" : "#1e1e1e"; ctx.lineWidth = Math.max(1, r / 5);
    ctx.lineCap = "round"; ctx.stroke(); ctx.lineCap = "butt";
  }
  function fmtTime(sec) {
    if (sec < 60) return sec.toFixed(1) + " s";
    const m = Math.floor(sec / 60), s = sec - 60 * m;
    return m + " min " + s.toFixed(1).padStart(4, "0") + " s";
  }
  function draw() {
    if (!bg) return;
    const f = frame, tick = TICKS[f];
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.drawImage(bg, 0, 0);
    if (D.path.length > 1 && (M.formation_tick === null || tick >= M.formation_tick)) {
      ctx.beginPath();
      D.path.forEach((p, i) => (i ? ctx.lineTo(X(p[0]), Y(p[1])) : ctx.moveTo(X(p[0]), Y(p[1]))));
      ctx.strokeStyle = S.path; ctx.globalAlpha = 0.85; ctx.lineJoin = "round";
      ctx.lineWidth = Math.max(2, scale / 30) * dpr; ctx.stroke(); ctx.globalAlpha = 1;
      drawLandmarks(ctx);
    }
    if (I) drawItems(f, false);
    for (let i = 0; i < N; i++) if (LED[f * N + i] === DEAD) drawRobot(f, i);
    for (let i = 0; i < N; i++) if (LED[f * N + i] !== DEAD) drawRobot(f, i);
    if (I) drawItems(f, true);
    // title band
    const t = tick * M.tick_seconds;
    ctx.fillStyle = S.text; ctx.textBaseline = "middle";
    ctx.font = (15 * dpr) + "px system-ui, 'DejaVu Sans', sans-serif";
    ctx.fillText("t = " + fmtTime(t) + "    tick " + tick, MARGIN * dpr, BAND / 2 * dpr + 2 * dpr);
    ctx.textAlign = "right"; ctx.fillStyle = "#666";
    ctx.fillText("frame " + f + " / " + (F - 1), canvas.width - MARGIN * dpr, BAND / 2 * dpr + 2 * dpr);
    ctx.textAlign = "left";
    updatePanel(f);
    slider.value = String(f);
    readout.textContent = "t = " + fmtTime(t) + ", tick " + tick;
    const root = document.documentElement;
    root.dataset.frame = String(f); root.dataset.rendered = "true";
  }

  // ---------------------------------------------------------------- side panel
  const stateRows = [], labelRows = [];
  let itemRows = [], metricRows = [];
  function swatch(colour, name) {
    const s = document.createElement("span");
    s.className = "sw";
    const led = S.leds.find(l => l.name === name);
    if (led && led.ring && !led.dashed) {
      s.style.background = led.fill; s.style.boxShadow = "inset 0 0 0 3px " + led.ring;
    } else if (led && led.dashed) {
      s.style.background = led.fill; s.style.border = "2px dashed " + led.fill;
      s.style.outline = "1px solid #fff"; s.style.outlineOffset = "-3px";
    } else s.style.background = colour;
    if (!name) { s.style.borderStyle = "dotted"; s.title = "not entered in this run"; }
    else if (name === "white") s.style.borderColor = "#888";
    return s;
  }
  function buildPanel() {
    const st = document.getElementById("states");
    M.states.forEach((name, i) => {
      const tr = st.insertRow(); const c0 = tr.insertCell(), c1 = tr.insertCell(), c2 = tr.insertCell();
      const cname = S.state_colour_names[i];
      c0.appendChild(swatch(S.state_colours[i] || S.unseen, cname)); c0.style.width = "18px";
      c1.textContent = name; c1.title = cname ? ("LED " + cname) : "not entered in this run";
      c2.className = "n"; stateRows.push([tr, c2]);
    });
    let anyDead = false;
    for (let k = 0; k < LED.length && !anyDead; k++) anyDead = LED[k] === DEAD;
    if (anyDead) {
      const tr = st.insertRow(); const c0 = tr.insertCell(), c1 = tr.insertCell(), c2 = tr.insertCell();
      const s = document.createElement("span"); s.className = "sw"; s.style.background = S.dead;
      c0.appendChild(s); c1.textContent = "failed"; c2.className = "n"; stateRows.push([tr, c2]);
    }
    const lt = document.getElementById("labels");
    if (!L) lt.insertRow().insertCell().textContent = "none";
    M.labels.forEach((name, j) => {
      const tr = lt.insertRow(); const c1 = tr.insertCell(), c2 = tr.insertCell();
      const ft = M.label_transitions[j];
      c1.textContent = name;
      if (ft) {
        const span = document.createElement("span"); span.className = "muted";
        span.textContent = "  " + ft[0] + " \u2192 " + ft[1]; c1.appendChild(span);
      }
      c2.className = "n"; labelRows.push([tr, c2]);
    });
    const extra = document.getElementById("extra");
    function section(title, names) {
      const h = document.createElement("h2"); h.textContent = title; extra.appendChild(h);
      const t = document.createElement("table"); extra.appendChild(t);
      return names.map((name) => {
        const tr = t.insertRow(); const c1 = tr.insertCell(), c2 = tr.insertCell();
        c1.textContent = name; c2.className = "n"; return [tr, c2];
      });
    }
    if (I) {
      itemRows = section("Items", I.kinds.flatMap(k => [k.name + " delivered", k.name + " on the floor", k.name + " carried"]));
    }
    if (MX) metricRows = section("Metrics (at this frame)", MX.names);
    const p = document.getElementById("pathinfo");
    if (!A.goal) {
      p.textContent = "no goal in this arena"; p.className = "muted";
    } else if (D.path.length > 1) {
      const len = M.path_length_m === null || M.path_length_m === undefined ? "" : M.path_length_m.toFixed(2) + " m, ";
      p.innerHTML = "";
      const sw = document.createElement("span"); sw.className = "sw";
      sw.style.borderRadius = "2px"; sw.style.height = "5px"; sw.style.background = S.path; sw.style.border = "none";
      p.appendChild(sw);
      const k = D.path.length - 2;
      p.appendChild(document.createTextNode(" formed at tick " + M.formation_tick + " (" +
        fmtTime(M.formation_tick * M.tick_seconds) + "): " + len + "through " + k +
        (k === 1 ? " robot" : " robots")));
    } else {
      p.textContent = "no path formed in this run"; p.className = "muted";
    }
  }
  function updatePanel(f) {
    const counts = new Array(NS + 1).fill(0);
    for (let i = 0; i < N; i++) {
      const k = f * N + i;
      if (LED[k] === DEAD) counts[NS]++; else if (STATE[k] < NS) counts[STATE[k]]++;
    }
    stateRows.forEach(([tr, cell], i) => {
      cell.textContent = counts[i]; tr.className = counts[i] ? "" : "zero";
    });
    labelRows.forEach(([tr, cell], j) => {
      const v = FIRED[f * L + j]; cell.textContent = v; tr.className = v ? "" : "zero";
    });
    if (I) {
      const floor = new Array(IK).fill(0), held = new Array(IK).fill(0);
      for (let j = 0; j < IM; j++) {
        const h = IHOLD[f * IM + j];
        if (h === -1) floor[IKIND[j]]++; else if (h >= 0) held[IKIND[j]]++;
      }
      for (let k = 0; k < IK; k++) {
        [IDELIV[f * IK + k], floor[k], held[k]].forEach((v, q) => {
          const [tr, cell] = itemRows[3 * k + q]; cell.textContent = v; tr.className = v ? "" : "zero";
        });
      }
    }
    metricRows.forEach(([tr, cell], k) => {
      const v = MVAL[f * MK + k];
      cell.textContent = Number.isFinite(v) ? (Number.isInteger(v) ? String(v) : v.toFixed(3)) : "\u2013";
    });
  }

  // ---------------------------------------------------------------- controls
  const slider = document.getElementById("scrub"), readout = document.getElementById("readout");
  const btn = document.getElementById("playpause"), speedSel = document.getElementById("speed");
  slider.max = String(F - 1);
  const SPEEDS = [0.1, 0.25, 0.5, 1, 2, 5, 10, 20, 50, 100, 200];
  const ticksRun = M.ticks_run || (TICKS[F - 1] + 1);
  const total = Math.max(1, ticksRun - TICKS[0]) * M.tick_seconds;
  let defaultSpeed = SPEEDS.find(s => total / s <= 60) || SPEEDS[SPEEDS.length - 1];
  if (defaultSpeed < 1) defaultSpeed = 1;
  for (const s of SPEEDS) {
    const o = document.createElement("option"); o.value = String(s); o.textContent = s + "\u00d7";
    speedSel.appendChild(o);
  }
  function setSpeed(s) {
    s = Number(s);
    if (!(s > 0)) return;
    speed = s;
    if (!SPEEDS.includes(s)) {
      const o = document.createElement("option"); o.value = String(s); o.textContent = s + "\u00d7";
      speedSel.appendChild(o);
    }
    speedSel.value = String(s);
  }
  speedSel.addEventListener("change", () => setSpeed(speedSel.value));

  function setFrame(n) {
    n = Math.round(Number(n));
    if (!Number.isFinite(n)) return frame;
    frame = Math.max(0, Math.min(F - 1, n));
    draw();
    return frame;
  }
  let last = null, acc = 0;
  function loop(now) {
    if (!playing) return;
    if (last !== null) {
      acc += (now - last) / 1000 * speed;
      const per = D.tick_stride * M.tick_seconds;   // seconds of run per frame
      const adv = Math.floor(acc / per);
      if (adv > 0) {
        acc -= adv * per;
        if (frame + adv >= F - 1) { setFrame(F - 1); pause(); return; }
        setFrame(frame + adv);
      }
    }
    last = now;
    requestAnimationFrame(loop);
  }
  function play() {
    if (playing) return;
    if (frame >= F - 1) setFrame(0);
    playing = true; last = null; acc = 0; btn.innerHTML = "&#10074;&#10074;"; btn.title = "pause (space)";
    requestAnimationFrame(loop);
  }
  function pause() {
    playing = false; btn.innerHTML = "&#9654;"; btn.title = "play (space)";
  }
  btn.addEventListener("click", () => (playing ? pause() : play()));
  document.getElementById("back").addEventListener("click", () => { pause(); setFrame(frame - 1); });
  document.getElementById("fwd").addEventListener("click", () => { pause(); setFrame(frame + 1); });
  slider.addEventListener("input", () => setFrame(slider.value));
  document.addEventListener("keydown", (e) => {
    if (e.target && e.target.tagName === "SELECT") return;
    if (e.key === " ") { e.preventDefault(); playing ? pause() : play(); }
    else if (e.key === "ArrowRight" && e.target !== slider) { pause(); setFrame(frame + (e.shiftKey ? 10 : 1)); }
    else if (e.key === "ArrowLeft" && e.target !== slider) { pause(); setFrame(frame - (e.shiftKey ? 10 : 1)); }
    else if (e.key === "Home") { setFrame(0); }
    else if (e.key === "End") { setFrame(F - 1); }
  });

  // ---------------------------------------------------------------- header, start
  document.getElementById("title").textContent = M.behavior + " @ " + A.name;
  document.getElementById("subtitle").textContent = "seed " + M.seed + ", " + N + " robots, " +
    fmtTime(ticksRun * M.tick_seconds) + " (" + ticksRun + " ticks)";
  if (D.tick_stride > 1) {
    const note = document.getElementById("note");
    note.hidden = false;
    note.textContent = "showing 1 tick in " + D.tick_stride + " (" + F + " frames)";
  }
  buildPanel();
  window.replay = {
    get frame() { return frame; },
    get frames() { return F; },
    get playing() { return playing; },
    get speed() { return speed; },
    set speed(s) { setSpeed(s); },
    setFrame, play, pause,
    step(d) { pause(); return setFrame(frame + (d === undefined ? 1 : d)); },
    pixelOf(i) { return px(frame, i); },
    worldToPixel(x, y) { return [X(x), Y(y)]; },
    get radiusPx() { return S.robot_radius * scale * dpr; },
    recordOf(f) { return RECS[f === undefined ? frame : f]; },
    tickOf(f) { return TICKS[f === undefined ? frame : f]; },
    data: D,
  };
  const q = new URLSearchParams(window.location.search);
  setSpeed(q.has("speed") ? q.get("speed") : defaultSpeed);
  if (q.has("frame")) frame = Math.max(0, Math.min(F - 1, Math.round(Number(q.get("frame")) || 0)));
  window.addEventListener("resize", resize);
  resize();
  if (q.get("play") === "1" && !q.has("frame")) play();
})();
