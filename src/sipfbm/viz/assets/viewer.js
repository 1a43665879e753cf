// The sipfbm viewer: the rig in 3-D (three.js), playback controls and plots that follow the time slider.
// Data: the JSON in <script id="sipfbm-data"> (written by sipfbm.viz.viewer), and, when the page is opened
// with ?live=ws://127.0.0.1:PORT/PATH (or the data's "live" url), batches of frames from a WebSocket in the
// same format (see sipfbm/viz/viewer.py). window.sipfbmViewer exposes append/setFrame/state.
(function () {
  'use strict';
  const DATA = JSON.parse(document.getElementById('sipfbm-data').textContent);
  const rig = DATA.rig;
  const NPT = 7;  // points per frame: A, C1, B, C2, D, B3, P (sipfbm.viz.frames.POINT_NAMES)
  const run = { t: [], pts: [], tilt: [], tau: [], base: [], knocks: [], tEvent: null, status: '', message: '' };
  const view = { k: 0, time: 0, playing: false, speed: DATA.speed || 1, dirty: true, live: false, stale: false,
                 arrivals: [], staticAt: -1e9 };
  const $ = (id) => document.getElementById(id);
  const slider = $('slider');

  function append(batch) {
    const n = (batch.t || []).length;
    for (let i = 0; i < n; i++) {
      run.t.push(batch.t[i]);
      run.pts.push(batch.points.slice(i * NPT * 3, (i + 1) * NPT * 3));
      run.tilt.push(batch.tilt[i]);
      run.tau.push([batch.tau[2 * i], batch.tau[2 * i + 1]]);
      run.base.push([batch.base[2 * i], batch.base[2 * i + 1]]);
    }
    if (batch.knocks) run.knocks = run.knocks.concat(batch.knocks);
    if (batch.t_event !== undefined && batch.t_event !== null) run.tEvent = batch.t_event;
    if (batch.status) run.status = batch.status;
    if (batch.message !== undefined) run.message = batch.message;
    slider.max = Math.max(0, run.t.length - 1);
    view.dirty = true;
    view.arrivals.push(performance.now());
    if (view.live && $('follow').checked && run.t.length) { view.k = run.t.length - 1; view.time = run.t[view.k]; }
    view.stale = true;  // drawn by the next animation frame: a burst of messages costs one redraw
  }

  // ---- the 3-D scene (z up, metres, the base frame Sigma_0) ----
  const canvas = $('view');
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xe9edf3);
  const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 20);
  camera.up.set(0, 0, 1);
  const size = 2 * rig.L + rig.h;
  const target = new THREE.Vector3(rig.L, 0.5 * rig.L, 0.4 * rig.h);
  camera.position.set(rig.L + 0.6 * size, -1.1 * size, 0.3 + 0.7 * rig.h);  // the MJCF's camera "rig"
  const controls = new THREE.OrbitControls(camera, canvas);
  controls.target.copy(target);
  controls.update();
  controls.addEventListener('change', () => { view.redraw = true; });
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8f99, 2.2));
  const sun = new THREE.DirectionalLight(0xffffff, 1.8);
  sun.position.set(rig.L + 0.3, -0.5, 1.5);
  scene.add(sun);
  const floor = new THREE.Mesh(new THREE.PlaneGeometry(8 * rig.L, 8 * rig.L),
                               new THREE.MeshStandardMaterial({ color: 0xd3d6dc, roughness: 0.95 }));
  floor.position.set(rig.L, 0.5 * rig.L, rig.floor_z);
  scene.add(floor);
  const grid = new THREE.GridHelper(8 * rig.L, 16, 0xa9aeb8, 0xbfc3cb);
  grid.rotation.x = Math.PI / 2;
  grid.position.set(rig.L, 0.5 * rig.L, rig.floor_z + 1e-4);
  scene.add(grid);

  const mat = (c) => new THREE.MeshStandardMaterial({ color: c, roughness: 0.5, metalness: 0.1 });
  const COLORS = { actuated: mat(0x336bc7), passive: mat(0x26a699), pendulum: mat(0xd9382e),
                   tip: mat(0x262626), joint: mat(0xd9d9d9), housing: mat(0x595961) };
  const unitRod = new THREE.CylinderGeometry(1, 1, 1, 20);  // along y, height 1
  const unitBall = new THREE.SphereGeometry(1, 20, 14);
  // [from point, to point, radius, material]
  const RODS = [[0, 1, 0.006, 'actuated'], [1, 2, 0.006, 'passive'], [4, 3, 0.006, 'actuated'],
                [3, 5, 0.006, 'passive'], [2, 6, 0.008, 'pendulum']];
  const BALLS = [[1, 0.009, 'joint'], [3, 0.009, 'joint'], [2, 0.013, 'joint'], [6, 0.014, 'tip']];
  const rods = RODS.map(([, , r, m]) => { const o = new THREE.Mesh(unitRod, COLORS[m]); o.userData.r = r; scene.add(o); return o; });
  const balls = BALLS.map(([, r, m]) => { const o = new THREE.Mesh(unitBall, COLORS[m]); o.scale.setScalar(r); scene.add(o); return o; });
  for (const x of [0, 2 * rig.L]) {
    const h = -rig.floor_z - 0.004;
    const m = new THREE.Mesh(unitRod, COLORS.housing);
    m.scale.set(0.022, h, 0.022);
    m.rotation.x = Math.PI / 2;
    m.position.set(x, 0, rig.floor_z + h / 2);
    scene.add(m);
  }
  const arrow = new THREE.ArrowHelper(new THREE.Vector3(1, 0, 0), new THREE.Vector3(), 0.12, 0xf08c00, 0.03, 0.02);
  arrow.visible = false;
  scene.add(arrow);

  const Y = new THREE.Vector3(0, 1, 0), va = new THREE.Vector3(), vb = new THREE.Vector3(), dir = new THREE.Vector3();
  const point = (p, i, v) => v.set(p[3 * i], p[3 * i + 1], p[3 * i + 2]);
  function pose(p) {
    RODS.forEach(([i, j], n) => {
      point(p, i, va); point(p, j, vb);
      dir.subVectors(vb, va);
      const len = dir.length();
      const o = rods[n];
      o.position.addVectors(va, vb).multiplyScalar(0.5);
      o.quaternion.setFromUnitVectors(Y, len > 0 ? dir.divideScalar(len) : Y);
      o.scale.set(o.userData.r, len, o.userData.r);
    });
    BALLS.forEach(([i], n) => point(p, i, balls[n].position));
  }

  function knockAt(t) {
    const step = run.t.length > 1 ? run.t[1] - run.t[0] : 0;
    return run.knocks.find((kn) => kn.t <= t && t < kn.t + Math.max(kn.duration, step, 0.3 * view.speed)) || null;  // on screen 0.3 s at least
  }

  function showKnock(kn, p) {
    arrow.visible = !!kn && (kn.force[0] !== 0 || kn.force[1] !== 0);
    $('knock').style.display = kn ? 'block' : 'none';
    if (!kn) return;
    $('knock').textContent = `KNOCK ${kn.force[0].toFixed(2)}, ${kn.force[1].toFixed(2)} N`;
    if (!arrow.visible) return;
    const arm = kn.arm === null || kn.arm === undefined ? rig.h : kn.arm;
    point(p, 2, va); point(p, 6, vb);
    const at = va.clone().lerp(vb, arm / rig.h);
    dir.set(kn.force[0], kn.force[1], 0).normalize();
    arrow.setDirection(dir);
    arrow.position.copy(at).addScaledVector(dir, -0.12);
  }

  // ---- plots (2-D canvas): static traces drawn once per data change, a cursor per frame ----
  const PLOTS = ['plot-tilt', 'plot-tau', 'plot-base'].map((id) => ({ el: $(id), bg: document.createElement('canvas') }));
  const PAD = { l: 38, r: 8, t: 6, b: 18 };
  function extent(values) {
    let lo = Infinity, hi = -Infinity;
    for (const v of values) if (Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    if (!Number.isFinite(lo)) { lo = -1; hi = 1; }
    if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
    const m = 0.06 * (hi - lo);
    return [lo - m, hi + m];
  }
  function frame(plot, xr, yr) {
    const w = plot.el.width, h = plot.el.height;
    return { X: (x) => PAD.l + (w - PAD.l - PAD.r) * (x - xr[0]) / (xr[1] - xr[0]),
             Y: (y) => h - PAD.b - (h - PAD.t - PAD.b) * (y - yr[0]) / (yr[1] - yr[0]), w, h, xr, yr };
  }
  function axes(g, f, xlabel) {
    g.strokeStyle = '#c8cdd6'; g.fillStyle = '#5b6270'; g.font = `${10 * devicePixelRatio}px system-ui`;
    g.strokeRect(PAD.l, PAD.t, f.w - PAD.l - PAD.r, f.h - PAD.t - PAD.b);
    g.fillText(f.yr[1].toPrecision(3), 2, PAD.t + 10 * devicePixelRatio);
    g.fillText(f.yr[0].toPrecision(3), 2, f.h - PAD.b);
    g.fillText(xlabel(f.xr[0]), PAD.l, f.h - 4);
    const right = xlabel(f.xr[1]);
    g.fillText(right, f.w - PAD.r - g.measureText(right).width, f.h - 4);
  }
  function line(g, f, xs, ys, color) {
    g.strokeStyle = color; g.lineWidth = 1.5 * devicePixelRatio; g.beginPath();
    let pen = false;
    for (let i = 0; i < xs.length; i++) {
      if (!Number.isFinite(ys[i]) || !Number.isFinite(xs[i])) { pen = false; continue; }
      pen ? g.lineTo(f.X(xs[i]), f.Y(ys[i])) : g.moveTo(f.X(xs[i]), f.Y(ys[i]));
      pen = true;
    }
    g.stroke();
  }
  function timeMarks(g, f) {
    g.fillStyle = 'rgba(240,140,0,0.3)';
    for (const kn of run.knocks) g.fillRect(f.X(kn.t), PAD.t, Math.max(2, f.X(kn.t + kn.duration) - f.X(kn.t)), f.h - PAD.t - PAD.b);
    if (run.tEvent !== null) {
      g.strokeStyle = '#c81e1e'; g.lineWidth = 2 * devicePixelRatio; g.beginPath();
      g.moveTo(f.X(run.tEvent), PAD.t); g.lineTo(f.X(run.tEvent), f.h - PAD.b); g.stroke();
    }
  }
  function drawStatic() {
    for (const p of PLOTS) {
      const r = p.el.getBoundingClientRect();
      p.el.width = p.bg.width = Math.max(50, Math.round(r.width * devicePixelRatio));
      p.el.height = p.bg.height = Math.max(50, Math.round(r.height * devicePixelRatio));
    }
    const tr = run.t.length ? [run.t[0], Math.max(run.t[run.t.length - 1], run.t[0] + 1e-6)] : [0, 1];
    const secs = (x) => `${x.toFixed(2)} s`;
    const [tilt, tau, base] = PLOTS;
    let g = tilt.bg.getContext('2d'), f = frame(tilt, tr, extent([0, ...run.tilt]));
    timeMarks(g, f); axes(g, f, secs); line(g, f, run.t, run.tilt, '#1e50aa'); tilt.f = f;
    g = tau.bg.getContext('2d');
    const t1 = run.tau.map((v) => v[0]), t2 = run.tau.map((v) => v[1]);
    f = frame(tau, tr, extent(t1.concat(t2)));
    timeMarks(g, f); axes(g, f, secs); line(g, f, run.t, t1, '#336bc7'); line(g, f, run.t, t2, '#e08a00'); tau.f = f;
    g = base.bg.getContext('2d');
    const xs = run.base.map((v) => 1e3 * v[0]), ys = run.base.map((v) => 1e3 * v[1]);
    const xr = extent(xs), yr = extent(ys), half = Math.max(xr[1] - xr[0], yr[1] - yr[0]) / 2;
    const cx = (xr[0] + xr[1]) / 2, cy = (yr[0] + yr[1]) / 2;
    f = frame(base, [cx - half, cx + half], [cy - half, cy + half]);
    axes(g, f, (x) => x.toPrecision(4)); line(g, f, xs, ys, '#26a699'); base.f = f;
    view.dirty = false;
  }
  function drawCursors(k) {
    const t = run.t[k];
    PLOTS.forEach((p, n) => {
      const g = p.el.getContext('2d');
      g.clearRect(0, 0, p.el.width, p.el.height);
      g.drawImage(p.bg, 0, 0);
      if (t === undefined) return;
      g.fillStyle = g.strokeStyle = '#1d1f24'; g.lineWidth = devicePixelRatio;
      if (n < 2) {
        g.beginPath(); g.moveTo(p.f.X(t), PAD.t); g.lineTo(p.f.X(t), p.el.height - PAD.b); g.stroke();
      } else {
        g.beginPath(); g.arc(p.f.X(1e3 * run.base[k][0]), p.f.Y(1e3 * run.base[k][1]), 4 * devicePixelRatio, 0, 7); g.fill();
      }
    });
  }

  // ---- time, controls and the render loop ----
  function indexAt(t) {  // the last frame at or before t
    let lo = 0, hi = run.t.length - 1;
    if (hi < 0 || t <= run.t[0]) return 0;
    while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (run.t[mid] <= t) lo = mid; else hi = mid - 1; }
    return lo;
  }
  function setFrame(k) {
    view.k = Math.max(0, Math.min(k, run.t.length - 1));
    view.time = run.t[view.k] || 0;
    slider.value = view.k;
    show();
  }
  function show() {
    const k = view.k, p = run.pts[k];
    view.stale = false;
    view.redraw = true;
    if (!p) return;
    // the plots' traces: at once for a file, at most 4 times a second while a live stream grows them
    if (view.dirty && (!view.live || performance.now() - view.staticAt > 250)) { drawStatic(); view.staticAt = performance.now(); }
    pose(p);
    const kn = knockAt(run.t[k]);
    showKnock(kn, p);
    const fmt = (v, d) => (Number.isFinite(v) ? (v >= 0 ? '+' : '') + v.toFixed(d) : '  n/a');
    $('readout').textContent = `t    ${run.t[k].toFixed(3)} s\ntilt ${run.tilt[k].toFixed(2)} deg\n` +
      `tau1 ${fmt(run.tau[k][0], 4)} N m\ntau2 ${fmt(run.tau[k][1], 4)} N m`;
    $('time').textContent = `${run.t[k].toFixed(3)} / ${run.t[run.t.length - 1].toFixed(3)} s`;
    const stopped = run.tEvent !== null && run.t[k] >= run.tEvent - 1e-9;
    $('banner').style.display = stopped ? 'block' : 'none';
    if (stopped) $('banner').textContent = `STOPPED (${run.status}) at ${run.tEvent.toFixed(3)} s` + (run.message ? `: ${run.message}` : '');
    drawCursors(k);
  }
  function resize() {
    const r = canvas.parentElement.getBoundingClientRect();
    renderer.setSize(r.width, r.height, false);
    camera.aspect = r.width / Math.max(1, r.height);
    camera.updateProjectionMatrix();
    view.dirty = true;
    show();
  }
  const playBtn = $('play');
  function setPlaying(on) {
    if (on && view.k >= run.t.length - 1 && !view.live) setFrame(0);
    view.playing = on;
    playBtn.textContent = on ? 'Pause' : 'Play';
  }
  playBtn.addEventListener('click', () => setPlaying(!view.playing));
  window.addEventListener('keydown', (e) => { if (e.code === 'Space' && e.target.tagName !== 'INPUT') { e.preventDefault(); setPlaying(!view.playing); } });
  slider.addEventListener('input', () => { setPlaying(false); setFrame(Number(slider.value)); });
  const speedSel = $('speed');
  for (const s of [0.05, 0.1, 0.25, 0.5, 1, 2, 4]) speedSel.add(new Option(`x${s}`, s, false, s === view.speed));
  if (![...speedSel.options].some((o) => o.selected)) speedSel.add(new Option(`x${view.speed}`, view.speed, true, true));
  speedSel.addEventListener('change', () => { view.speed = Number(speedSel.value); });
  window.addEventListener('resize', resize);

  let last = null;
  function tick(now) {
    if (view.playing && last !== null && run.t.length) {
      view.time += view.speed * (now - last) / 1000;
      const end = run.t[run.t.length - 1];
      if (view.time >= end && !view.live) { view.time = end; setPlaying(false); }
      const k = indexAt(view.time);
      if (k !== view.k) { view.k = k; view.stale = true; }
    }
    if (view.stale || (view.dirty && view.live)) { slider.value = view.k; show(); }
    last = now;
    if (view.redraw) { renderer.render(scene, camera); view.redraw = false; }  // only when something moved
    requestAnimationFrame(tick);
  }

  // ---- a live stream (the same batches as the embedded data) ----
  function connect(url) {
    view.live = true;
    $('live').hidden = false;
    const ws = new WebSocket(url);
    ws.onmessage = (ev) => append(JSON.parse(ev.data));
    ws.onclose = () => { $('live').lastChild.textContent = ' live stream closed'; };
  }

  append(DATA);
  $('meta').textContent = [DATA.title, DATA.description, run.knocks.length ? `${run.knocks.length} knock(s), shaded` : '',
                           run.tEvent !== null ? `stopped at ${run.tEvent.toFixed(3)} s (${run.status})` : '']
    .filter(Boolean).join('\n');
  resize();
  setFrame(0);
  const liveUrl = new URLSearchParams(location.search).get('live') || (DATA.live && DATA.live.url);
  if (liveUrl) connect(liveUrl);
  requestAnimationFrame(tick);
  window.sipfbmViewer = { append, setFrame, setPlaying, state: () => ({ k: view.k, n: run.t.length, t: view.time, playing: view.playing,
                                                       batches: view.arrivals.length - 1, arrivals: view.arrivals.slice(1) }) };
})();
