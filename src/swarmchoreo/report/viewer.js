/* swarmchoreo real-time viewer: reads the show from the JSON block #swarmchoreo-data, draws it on a
 * 2D canvas with its own perspective projection, plays it against the wall clock (or the song's
 * clock while the song plays) and publishes window.swarmchoreoViewer. No library, no network. */
(function () {
  'use strict';
  var D = JSON.parse(document.getElementById('swarmchoreo-data').textContent);
  var N = D.n, S = D.samples, T0 = D.t0, T1 = D.t1, DT = D.dt;

  function b64(s) {
    var bin = atob(s), out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out.buffer;
  }
  function ints(spec) {  // int16 (quantized) -> Float32Array of metres (or m/s)
    var q = new Int16Array(b64(spec.data)), out = new Float32Array(q.length);
    var step = spec.step, mid = spec.mid;
    for (var i = 0; i < q.length; i++) out[i] = mid[i % 3] + step * q[i];
    return out;
  }
  var POS = ints(D.pos), VEL = ints(D.vel);           // (S, N, 3)
  var SEP = new Float32Array(b64(D.sep));             // (S,) closest-pair separation per sample
  var PAIR = new Int32Array(b64(D.pair));             // (S, 2)
  var INV = [1 / D.radii[0], 1 / D.radii[1], 1 / D.radii[2]];
  var segs = D.segments, marks = D.marks;
  // where a segment's command keeps only part of the lag correction, say how much
  function keptText(s) {
    return (s.kept !== undefined && s.kept < 1) ? '  (sync ' + Math.round(100 * s.kept) + ' % of the correction)' : '';
  }

  // -- motion: cubic Hermite between samples (positions and velocities) --------------------------
  function locate(t) {
    var x = (Math.min(Math.max(t, T0), T1) - T0) / DT;
    var k = Math.min(Math.floor(x), S - 2);
    if (k < 0) k = 0;
    return [k, Math.min(Math.max(x - k, 0), 1)];
  }
  function positionsAt(t, out) {
    var kl = locate(t), k = kl[0], u = kl[1];
    var u2 = u * u, u3 = u2 * u;
    var h00 = 2 * u3 - 3 * u2 + 1, h10 = (u3 - 2 * u2 + u) * DT, h01 = -2 * u3 + 3 * u2, h11 = (u3 - u2) * DT;
    var a = k * N * 3, b = a + N * 3;
    for (var i = 0; i < N * 3; i++) {
      out[i] = h00 * POS[a + i] + h10 * VEL[a + i] + h01 * POS[b + i] + h11 * VEL[b + i];
    }
    return out;
  }
  function speedsAt(t, out) {
    var kl = locate(t), k = kl[0], u = kl[1], a = k * N * 3, b = a + N * 3;
    for (var d = 0; d < N; d++) {
      var s = 0;
      for (var c = 0; c < 3; c++) {
        var v = (1 - u) * VEL[a + 3 * d + c] + u * VEL[b + 3 * d + c];
        s += v * v;
      }
      out[d] = Math.sqrt(s);
    }
    return out;
  }
  function separation(p, i, j) {
    var s = 0;
    for (var c = 0; c < 3; c++) { var d = (p[3 * i + c] - p[3 * j + c]) * INV[c]; s += d * d; }
    return Math.sqrt(s);
  }
  function closestAt(t, p) {  // the closest pair among the closest pairs of the neighbouring samples
    var k = locate(t)[0], best = null;
    for (var m = Math.max(0, k - 1); m <= Math.min(S - 1, k + 2); m++) {
      var i = PAIR[2 * m], j = PAIR[2 * m + 1];
      if (i < 0) continue;
      var s = separation(p, i, j);
      if (best === null || s < best.separation) best = {indices: [i, j], names: [D.names[i], D.names[j]], separation: s};
    }
    return best;
  }
  function segmentAt(t) {
    var k = 0;
    while (k + 1 < segs.length && t >= segs[k + 1].start) k++;
    return k;
  }

  // -- page ------------------------------------------------------------------------------------------
  var $ = function (id) { return document.getElementById(id); };
  var view = $('view'), ctx = view.getContext('2d'), strip = $('strip'), sctx = strip.getContext('2d');
  var playBtn = $('play'), scrub = $('scrub'), clock = $('clock'), speedSel = $('speed'), segSel = $('segment');
  var info = $('info'), pairInfo = $('pair'), hoverTip = $('hover');
  var audio = $('song');
  scrub.min = T0; scrub.max = T1; scrub.step = 0.01; scrub.value = T0;
  segs.forEach(function (s, k) {
    var o = document.createElement('option');
    o.value = k; o.textContent = s.name + ' (' + s.start.toFixed(1) + '-' + s.end.toFixed(1) + ' s)' + keptText(s);
    segSel.appendChild(o);
  });
  var marksList = $('marks');
  marks.forEach(function (m) {
    var li = document.createElement('li');
    li.textContent = m.time.toFixed(2) + ' s  ' + m.drones[0] + '-' + m.drones[1] + '  ' + m.separation.toFixed(3) +
      ' (' + m.source + ')';
    li.onclick = function () { api.pause(); api.seek(m.time); };
    marksList.appendChild(li);
  });
  $('marks-box').style.display = marks.length ? '' : 'none';

  var opts = {names: false, trails: D.trails, box: true, pads: true, pair: true};
  ['names', 'trails', 'box', 'pads', 'pair'].forEach(function (key) {
    var box = $('opt-' + key);
    box.checked = opts[key];
    box.onchange = function () { opts[key] = box.checked; dirty = true; };
  });

  // -- camera: orbit around the box centre --------------------------------------------------------------
  var lo = D.bounds.min, hi = D.bounds.max;
  var centre = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2];
  var extent = Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
  var PRESETS = {audience: [-90, 14], top: [-90, 89.5], side: [0, 6]};
  var cam = {az: -90, el: 14, dist: 1.9 * extent, zoom: 1};
  function preset(name) {
    var p = PRESETS[name];
    cam.az = p[0]; cam.el = p[1]; cam.zoom = 1; cam.name = name; dirty = true;
  }
  preset('audience');
  ['audience', 'top', 'side'].forEach(function (name) { $('cam-' + name).onclick = function () { preset(name); }; });
  var basis;
  function updateBasis(w, h) {
    var az = cam.az * Math.PI / 180, el = cam.el * Math.PI / 180, d = cam.dist / cam.zoom;
    var eye = [centre[0] + d * Math.cos(el) * Math.cos(az), centre[1] + d * Math.cos(el) * Math.sin(az),
               centre[2] + d * Math.sin(el)];
    var f = [centre[0] - eye[0], centre[1] - eye[1], centre[2] - eye[2]];
    var fl = Math.hypot(f[0], f[1], f[2]); f = [f[0] / fl, f[1] / fl, f[2] / fl];
    var r = [f[1], -f[0], 0], rl = Math.hypot(r[0], r[1]) || 1; r = [r[0] / rl, r[1] / rl, 0];
    var u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]];
    basis = {eye: eye, f: f, r: r, u: u, focal: 0.5 * Math.min(w, h) / Math.tan(0.5 * 38 * Math.PI / 180),
             cx: w / 2, cy: h / 2};
  }
  function project(x, y, z, out, o) {  // -> out[o..o+2] = screen x, screen y, depth (<= 0: behind)
    var dx = x - basis.eye[0], dy = y - basis.eye[1], dz = z - basis.eye[2];
    var depth = dx * basis.f[0] + dy * basis.f[1] + dz * basis.f[2];
    var s = basis.focal / Math.max(depth, 1e-3);
    out[o] = basis.cx + s * (dx * basis.r[0] + dy * basis.r[1] + dz * basis.r[2]);
    out[o + 1] = basis.cy - s * (dx * basis.u[0] + dy * basis.u[1] + dz * basis.u[2]);
    out[o + 2] = depth;
  }
  var drag = null;
  view.addEventListener('mousedown', function (e) { drag = [e.clientX, e.clientY, cam.az, cam.el]; });
  window.addEventListener('mouseup', function () { drag = null; });
  view.addEventListener('mousemove', function (e) {
    var rect = view.getBoundingClientRect();
    mouse = [e.clientX - rect.left, e.clientY - rect.top];
    if (drag) {
      cam.az = drag[2] - 0.4 * (e.clientX - drag[0]);
      cam.el = Math.max(-89.5, Math.min(89.5, drag[3] + 0.4 * (e.clientY - drag[1])));
      cam.name = null;
    }
    dirty = true;
  });
  view.addEventListener('mouseleave', function () { mouse = null; dirty = true; });
  view.addEventListener('wheel', function (e) {
    e.preventDefault();
    cam.zoom = Math.max(0.3, Math.min(8, cam.zoom * Math.exp(-0.001 * e.deltaY)));
    dirty = true;
  }, {passive: false});

  // -- playback clock ---------------------------------------------------------------------------------------
  var audioBlocked = false, playing = false, speed = 1, showTime = T0, anchorT = T0, anchorWall = 0, lastAudio = -1;
  var OFFSET = D.audio ? D.audio.offset : 0;
  function wallTime() { return anchorT + speed * (performance.now() - anchorWall) / 1000; }
  function currentTime() { return playing ? Math.min(wallTime(), T1) : showTime; }
  function reanchor(t) { anchorT = t; anchorWall = performance.now(); showTime = t; }
  function songActive(t) {
    var st = t + OFFSET;
    return !!audio && !audioBlocked && isFinite(audio.duration) && st >= 0 && st < audio.duration;
  }
  function syncAudio(t, seek) {  // start, stop or re-seek the song to show time t
    if (!audio) return;
    if (playing && songActive(t)) {
      if (seek || audio.paused) { audio.currentTime = t + OFFSET; lastAudio = -1; }
      audio.playbackRate = speed;
      if (audio.paused) {
        var p = audio.play();
        if (p && p.catch) p.catch(function () { audioBlocked = true; });  // no sound allowed: play silently
      }
    } else {
      if (!audio.paused) audio.pause();
      if (seek && songActive(t)) audio.currentTime = t + OFFSET;
    }
  }
  function followAudio() {  // while the song plays, the song is the clock
    if (!audio || audio.paused || audio.seeking || audio.readyState < 3) return;
    var at = audio.currentTime;
    if (at === lastAudio) return;  // not advanced since the last look: keep the wall clock
    lastAudio = at;
    var t = at - OFFSET, drift = t - wallTime();
    if (Math.abs(drift) > 0.25) { audio.currentTime = wallTime() + OFFSET; lastAudio = -1; return; }
    anchorT = t; anchorWall = performance.now();
  }
  function setPlaying(on) {
    audioBlocked = false;
    if (on && currentTime() >= T1 - 1e-6) reanchor(T0);
    var t = currentTime();
    playing = !!on;
    reanchor(t);
    playBtn.textContent = playing ? 'Pause' : 'Play';
    syncAudio(t, false);
    dirty = true;
  }
  function setSpeed(v) {
    v = Number(v);
    if (!(v >= 0.25 && v <= 4)) throw new RangeError('speed must be between 0.25 and 4, got ' + v);
    var t = currentTime();
    speed = v; reanchor(t);
    if (audio) audio.playbackRate = v;
    speedSel.value = String(v);
    dirty = true;
  }
  function seek(t) {
    t = Math.min(Math.max(Number(t), T0), T1);
    reanchor(t); syncAudio(t, true); dirty = true;
  }
  playBtn.onclick = function () { setPlaying(!playing); };
  speedSel.onchange = function () { setSpeed(speedSel.value); };
  segSel.onchange = function () { seek(segs[Number(segSel.value)].start); };
  scrub.addEventListener('input', function () { seek(Number(scrub.value)); });
  window.addEventListener('keydown', function (e) {
    if (e.target && (e.target.tagName === 'SELECT' || e.target.tagName === 'INPUT') && e.key !== ' ') return;
    if (e.key === ' ' || e.code === 'Space') { e.preventDefault(); setPlaying(!playing); }
    else if (e.key === 'ArrowRight') { seek(currentTime() + 1); }
    else if (e.key === 'ArrowLeft') { seek(currentTime() - 1); }
  });
  strip.addEventListener('click', function (e) {
    var rect = strip.getBoundingClientRect();
    seek(T0 + (T1 - T0) * (e.clientX - rect.left) / rect.width);
  });

  // -- drawing -----------------------------------------------------------------------------------------------
  var P = new Float32Array(N * 3), SCR = new Float32Array(N * 3), SPD = new Float32Array(N);
  var TRAIL = 8, TP = new Float32Array(N * 3), TS = new Float32Array(TRAIL * N * 3);
  var order = new Array(N);
  for (var i0 = 0; i0 < N; i0++) order[i0] = i0;
  var mouse = null, dirty = true, frames = 0, fpsStart = performance.now(), fps = 0, lastDrawn = null;
  var tmp = new Float32Array(6);
  function sepColour(s) { return s < 1 ? '#d62728' : (s < 1.5 ? '#ff9f1c' : '#2ca02c'); }
  function speedColour(v) {
    var x = Math.max(0, Math.min(1, v / D.vmax));
    return 'hsl(' + (250 - 250 * x).toFixed(0) + ',80%,' + (35 + 20 * x).toFixed(0) + '%)';
  }
  function line3(a, b, colour, width) {
    project(a[0], a[1], a[2], tmp, 0); project(b[0], b[1], b[2], tmp, 3);
    if (tmp[2] <= 0 || tmp[5] <= 0) return;
    ctx.strokeStyle = colour; ctx.lineWidth = width;
    ctx.beginPath(); ctx.moveTo(tmp[0], tmp[1]); ctx.lineTo(tmp[3], tmp[4]); ctx.stroke();
  }
  function resize() {
    var dpr = window.devicePixelRatio || 1;
    [view, strip].forEach(function (c) {
      var w = c.clientWidth, h = c.clientHeight;
      if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
        c.width = Math.round(w * dpr); c.height = Math.round(h * dpr);
      }
    });
    stripImage = null; dirty = true;
  }
  window.addEventListener('resize', resize);

  function drawScene(t) {
    var dpr = window.devicePixelRatio || 1, w = view.width / dpr, h = view.height / dpr;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = '#f5f6fa'; ctx.fillRect(0, 0, w, h);
    updateBasis(w, h);
    if (opts.box && D.box) {
      var b0 = D.box.min, b1 = D.box.max;
      var c = [[b0[0], b0[1], b0[2]], [b1[0], b0[1], b0[2]], [b1[0], b1[1], b0[2]], [b0[0], b1[1], b0[2]],
               [b0[0], b0[1], b1[2]], [b1[0], b0[1], b1[2]], [b1[0], b1[1], b1[2]], [b0[0], b1[1], b1[2]]];
      var edges = [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4], [0, 4], [1, 5], [2, 6], [3, 7]];
      edges.forEach(function (e) { line3(c[e[0]], c[e[1]], 'rgba(90,90,110,0.55)', 1.2); });
    }
    if (opts.pads && D.pads) {
      ctx.fillStyle = 'rgba(120,120,140,0.35)';
      for (var q = 0; q < D.pads.length; q++) {
        var pad = D.pads[q];
        project(pad[0], pad[1], Math.max(pad[2], lo[2]), tmp, 0);
        if (tmp[2] <= 0) continue;
        var rr = Math.max(1.5, 0.12 * basis.focal / tmp[2]);
        ctx.fillRect(tmp[0] - rr, tmp[1] - rr * 0.5, 2 * rr, rr);
      }
    }
    positionsAt(t, P);
    for (var d = 0; d < N; d++) project(P[3 * d], P[3 * d + 1], P[3 * d + 2], SCR, 3 * d);
    var k = segmentAt(t), segColour = segs[k].color;
    if (D.colorBy === 'speed') speedsAt(t, SPD);
    if (opts.trails) {
      for (var m = 0; m < TRAIL; m++) {
        positionsAt(t - D.trailSeconds * (TRAIL - 1 - m) / (TRAIL - 1), TP);
        for (var d2 = 0; d2 < N; d2++) project(TP[3 * d2], TP[3 * d2 + 1], TP[3 * d2 + 2], TS, 3 * (m * N + d2));
      }
      ctx.strokeStyle = D.colorBy === 'speed' ? 'rgba(110,110,120,0.45)' : segColour;
      ctx.globalAlpha = D.colorBy === 'speed' ? 1 : 0.4; ctx.lineWidth = 1.5;
      ctx.beginPath();
      for (var d3 = 0; d3 < N; d3++) {
        for (var m2 = 0; m2 < TRAIL; m2++) {
          var o = 3 * (m2 * N + d3);
          if (TS[o + 2] <= 0) continue;
          if (m2 === 0) ctx.moveTo(TS[o], TS[o + 1]); else ctx.lineTo(TS[o], TS[o + 1]);
        }
      }
      ctx.stroke(); ctx.globalAlpha = 1;
    }
    order.sort(function (a, b) { return SCR[3 * b + 2] - SCR[3 * a + 2]; });  // far to near
    var body = 0.6 * Math.min(D.radii[0], D.radii[1]) * basis.focal;  // a drone: 0.6 of its collision radius
    for (var n = 0; n < N; n++) {
      var dd = order[n], depth = SCR[3 * dd + 2];
      if (depth <= 0) continue;
      var rad = Math.max(1.5, Math.min(10, body / depth));
      ctx.fillStyle = D.colorBy === 'speed' ? speedColour(SPD[dd]) : segColour;
      ctx.beginPath(); ctx.arc(SCR[3 * dd], SCR[3 * dd + 1], rad, 0, 2 * Math.PI); ctx.fill();
    }
    var pair = closestAt(t, P);
    var marked = marks.filter(function (mk) { return Math.abs(mk.time - t) <= Math.max(0.25, 0.5 * speed * DT); });
    if (opts.pair && pair) {
      var i = pair.indices[0], j = pair.indices[1];
      line3([P[3 * i], P[3 * i + 1], P[3 * i + 2]], [P[3 * j], P[3 * j + 1], P[3 * j + 2]], sepColour(pair.separation), 3);
    }
    marked.forEach(function (mk) {
      [mk.indices[0], mk.indices[1]].forEach(function (dm) {
        ctx.strokeStyle = '#d62728'; ctx.lineWidth = 2.5;
        ctx.beginPath(); ctx.arc(SCR[3 * dm], SCR[3 * dm + 1], 12, 0, 2 * Math.PI); ctx.stroke();
      });
    });
    ctx.font = '11px sans-serif'; ctx.fillStyle = '#222';
    if (opts.names) {
      for (var nn = 0; nn < N; nn++) {
        if (SCR[3 * nn + 2] > 0) ctx.fillText(D.names[nn], SCR[3 * nn] + 5, SCR[3 * nn + 1] - 5);
      }
    }
    var hovered = null;
    if (mouse) {
      var bestD = 12 * 12;
      for (var h2 = 0; h2 < N; h2++) {
        var ex = SCR[3 * h2] - mouse[0], ey = SCR[3 * h2 + 1] - mouse[1], e2 = ex * ex + ey * ey;
        if (SCR[3 * h2 + 2] > 0 && e2 < bestD) { bestD = e2; hovered = h2; }
      }
    }
    api.hovered = hovered === null ? null : D.names[hovered];
    if (hovered !== null) {
      hoverTip.style.display = 'block';
      hoverTip.style.left = (SCR[3 * hovered] + 12) + 'px'; hoverTip.style.top = (SCR[3 * hovered + 1] - 8) + 'px';
      hoverTip.textContent = D.names[hovered] + '  x ' + P[3 * hovered].toFixed(2) + '  y ' +
        P[3 * hovered + 1].toFixed(2) + '  z ' + P[3 * hovered + 2].toFixed(2) + ' m';
    } else {
      hoverTip.style.display = 'none';
    }
    info.textContent = segs[k].name + keptText(segs[k]);
    info.style.borderColor = segColour;
    pairInfo.textContent = pair ? ('closest ' + pair.names[0] + '-' + pair.names[1] + '  ' +
      pair.separation.toFixed(2)) : '';
    pairInfo.style.color = pair ? sepColour(pair.separation) : '';
    api.lastPair = pair;
  }

  var stripImage = null, SEPMAX = 1, SEPMIN = Infinity;
  for (var s0 = 0; s0 < S; s0++) {
    if (isFinite(SEP[s0])) { SEPMAX = Math.max(SEPMAX, SEP[s0]); SEPMIN = Math.min(SEPMIN, SEP[s0]); }
  }
  SEPMAX = Math.min(SEPMAX, 4) * 1.1;
  function drawStrip(t) {
    var dpr = window.devicePixelRatio || 1, w = strip.width / dpr, h = strip.height / dpr;
    sctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    var X = function (tt) { return w * (tt - T0) / (T1 - T0); };
    if (!stripImage) {
      sctx.fillStyle = '#fff'; sctx.fillRect(0, 0, w, h);
      var band = 16;
      segs.forEach(function (s) {
        sctx.fillStyle = s.color; sctx.fillRect(X(s.start), 0, Math.max(1, X(s.end) - X(s.start)), band);
      });
      var Y = function (v) { return h - 4 - (h - band - 8) * Math.min(v, SEPMAX) / SEPMAX; };
      sctx.strokeStyle = 'rgba(214,39,40,0.7)'; sctx.setLineDash([4, 3]); sctx.lineWidth = 1;
      sctx.beginPath(); sctx.moveTo(0, Y(1)); sctx.lineTo(w, Y(1)); sctx.stroke(); sctx.setLineDash([]);
      sctx.strokeStyle = '#333'; sctx.lineWidth = 1.6; sctx.beginPath();
      for (var q = 0; q < S; q++) {
        var x = X(T0 + q * DT), y = Y(isFinite(SEP[q]) ? SEP[q] : SEPMAX);
        if (q === 0) sctx.moveTo(x, y); else sctx.lineTo(x, y);
      }
      sctx.stroke();
      sctx.fillStyle = '#555'; sctx.font = '10px sans-serif'; sctx.textAlign = 'right';
      sctx.fillText('min separation ' + SEPMIN.toFixed(2) + ' (dashed: 1 = touching)', w - 4, h - 4);
      sctx.textAlign = 'left';
      marks.forEach(function (mk) {
        sctx.fillStyle = mk.source === 'proven' ? '#7b1fa2' : '#d62728';
        var mx = X(mk.time), my = Y(mk.separation);
        sctx.beginPath(); sctx.moveTo(mx, my - 7); sctx.lineTo(mx - 5, my + 3); sctx.lineTo(mx + 5, my + 3);
        sctx.closePath(); sctx.fill();
      });
      stripImage = sctx.getImageData(0, 0, strip.width, strip.height);
    } else {
      sctx.setTransform(1, 0, 0, 1, 0, 0); sctx.putImageData(stripImage, 0, 0); sctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    }
    sctx.strokeStyle = '#000'; sctx.lineWidth = 2;
    sctx.beginPath(); sctx.moveTo(X(t), 0); sctx.lineTo(X(t), h); sctx.stroke();
  }

  function frame() {
    if (playing) {
      followAudio();
      var t = wallTime();
      if (t >= T1) { showTime = T1; setPlaying(false); t = T1; }
      if (songActive(t) === (audio ? audio.paused : false)) syncAudio(t, false);
      showTime = t;
    }
    if (playing || dirty || lastDrawn !== showTime) {
      drawScene(showTime);
      drawStrip(showTime);
      scrub.value = showTime;
      clock.textContent = showTime.toFixed(2) + ' / ' + T1.toFixed(2) + ' s';
      segSel.value = String(segmentAt(showTime));
      lastDrawn = showTime; dirty = false;
      frames++;
    }
    var now = performance.now();
    if (now - fpsStart >= 1000) { fps = 1000 * frames / (now - fpsStart); frames = 0; fpsStart = now; }
    requestAnimationFrame(frame);
  }

  var api = {
    get time() { return currentTime(); },
    get duration() { return T1 - T0; },
    get start() { return T0; },
    get end() { return T1; },
    get playing() { return playing; },
    get speed() { return speed; },
    set speed(v) { setSpeed(v); },
    get fps() { return fps; },
    get camera() { return cam.name || null; },
    drones: D.names.slice(),
    segments: segs.map(function (s) { return {name: s.name, start: s.start, end: s.end, color: s.color}; }),
    marks: marks.map(function (m) { return {time: m.time, drones: m.drones.slice(), separation: m.separation, source: m.source}; }),
    audio: audio || null,
    offset: OFFSET,
    sampleInterval: DT,
    play: function () { setPlaying(true); },
    pause: function () { setPlaying(false); },
    seek: seek,
    setSpeed: setSpeed,
    camera_preset: preset,
    setCamera: preset,
    setOption: function (key, on) { opts[key] = !!on; $('opt-' + key).checked = !!on; dirty = true; },
    position: function (name) {
      var d = D.names.indexOf(name);
      if (d < 0) throw new Error('no drone named ' + name);
      positionsAt(currentTime(), P);
      return [P[3 * d], P[3 * d + 1], P[3 * d + 2]];
    },
    closestPair: function () {
      positionsAt(currentTime(), P);
      var c = closestAt(currentTime(), P);
      return c === null ? null : {names: c.names, separation: c.separation};
    },
    project: function (name) {  // screen position (CSS px within the view) of a drone now, for tests
      var d = D.names.indexOf(name);
      positionsAt(currentTime(), P);
      var r = view.getBoundingClientRect();
      updateBasis(r.width, r.height);
      project(P[3 * d], P[3 * d + 1], P[3 * d + 2], tmp, 0);
      return [tmp[0], tmp[1]];
    },
    hovered: null,
    lastPair: null
  };
  window.swarmchoreoViewer = api;
  // viewer.html#t=32.08 opens at that show time (the safety report links its closest pairs so)
  var atHash = /(?:^#|&)t=([0-9.]+)/.exec(window.location.hash || '');
  if (atHash) seek(Number(atHash[1]));
  resize();
  requestAnimationFrame(frame);
})();
