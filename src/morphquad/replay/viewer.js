// morphquad replay viewer: Canvas 2D, own perspective projection, painter's algorithm.
// Reads the payload from <script id="mq-data">; no network, no library. docs/replay.md.
(function () {
  "use strict";
  var errors = [];
  var D2R = Math.PI / 180;
  window.addEventListener("error", function (e) { errors.push(String(e.message || e)); status(); });
  var origError = console.error;
  console.error = function () {
    errors.push(Array.prototype.join.call(arguments, " "));
    origError.apply(console, arguments);
  };
  var DATA = JSON.parse(document.getElementById("mq-data").textContent);
  var RUNS = DATA.runs;
  var RUN_COLORS = ["#222222", "#1f5fbf", "#b8860b", "#7b2fa0", "#2a8a4a", "#c0392b"];
  var RAMP = [[49, 104, 212], [46, 170, 80], [220, 50, 47]];
  var VIEWS = {
    chase: { az: 210, el: 25 }, top: { az: 180, el: 90 }, side: { az: 90, el: 0 },
    front: { az: 0, el: 0 }, iso: { az: 225, el: 35 }
  };

  // ---- parameters from the URL hash: #t=2.5&paused=1&view=top&az=..&el=..&dist=..
  function parseHash() {
    var out = {};
    var h = (window.location.hash || "").replace(/^#/, "");
    h.split("&").forEach(function (kv) {
      if (!kv) return;
      var i = kv.indexOf("=");
      var k = decodeURIComponent(i < 0 ? kv : kv.slice(0, i));
      out[k] = i < 0 ? "1" : decodeURIComponent(kv.slice(i + 1));
    });
    return out;
  }
  var H = parseHash();
  function num(k, dflt) { var v = parseFloat(H[k]); return isFinite(v) ? v : dflt; }

  // ---- vector helpers (viewer frame: x north, y west, z up = diag(1, -1, -1) NED)
  function toV(p) { return [p[0], -p[1], -p[2]]; }
  function add(a, b) { return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]; }
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function mul(a, s) { return [a[0] * s, a[1] * s, a[2] * s]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) {
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  }
  function matVec(R, v) {
    return [R[0] * v[0] + R[1] * v[1] + R[2] * v[2], R[3] * v[0] + R[4] * v[1] + R[5] * v[2],
      R[6] * v[0] + R[7] * v[1] + R[8] * v[2]];
  }
  function qmat(q) { // quat_wb [w, x, y, z] -> R_wb, row-major
    var w = q[0], x = q[1], y = q[2], z = q[3];
    return [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
      2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
      2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)];
  }
  function slerp(a, b, s) {
    if (s === 0) return a;
    var d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    if (d < 0) { b = [-b[0], -b[1], -b[2], -b[3]]; d = -d; }
    var th = Math.acos(Math.min(1, d)), st = Math.sin(th), p, r;
    if (st < 1e-9) { p = 1 - s; r = s; } else { p = Math.sin((1 - s) * th) / st; r = Math.sin(s * th) / st; }
    var q = [p * a[0] + r * b[0], p * a[1] + r * b[1], p * a[2] + r * b[2], p * a[3] + r * b[3]];
    var n = Math.hypot(q[0], q[1], q[2], q[3]);
    return [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
  }
  function rampColor(s) {
    s = Math.max(0, Math.min(1, s));
    var j = s < 0.5 ? 0 : 1, u = s < 0.5 ? s / 0.5 : (s - 0.5) / 0.5;
    var c = [0, 1, 2].map(function (k) { return Math.round(RAMP[j][k] + (RAMP[j + 1][k] - RAMP[j][k]) * u); });
    return c;
  }
  function rgba(c, a) { return "rgba(" + c[0] + "," + c[1] + "," + c[2] + "," + a + ")"; }

  // ---- the state of a run at a time (frames interpolated; exact at a frame)
  function row(run, name, i, dim) {
    var a = run[name];
    if (!a) return null;
    var out = [];
    for (var k = 0; k < dim; k++) { var v = a[i * dim + k]; if (v === null) return null; out.push(v); }
    return out;
  }
  function lerpRow(run, name, i, s, dim) {
    var a = row(run, name, i, dim);
    if (a === null || s === 0 || i + 1 >= run.n) return a;
    var b = row(run, name, i + 1, dim);
    if (b === null) return a;
    return a.map(function (v, k) { return v + (b[k] - v) * s; });
  }
  function frameAt(run, t) {
    var ts = run.t, n = run.n;
    if (t <= ts[0]) return [0, 0];
    if (t >= ts[n - 1]) return [n - 1, 0];
    var lo = 0, hi = n - 1;
    while (hi - lo > 1) { var m = (lo + hi) >> 1; if (ts[m] <= t) lo = m; else hi = m; }
    var s = (t - ts[lo]) / (ts[lo + 1] - ts[lo]);
    return Math.abs(s) < 1e-9 ? [lo, 0] : [lo, s];
  }
  function stateAt(run, t) {
    if (!run.n) return null;
    var f = frameAt(run, t), i = f[0], s = f[1];
    var st = { i: i, s: s, t: run.t[i] };
    var F = DATA.fields;
    Object.keys(F).forEach(function (k) { if (k !== "quat_wb") st[k] = lerpRow(run, k, i, s, F[k]); });
    var q0 = row(run, "quat_wb", i, 4), q1 = i + 1 < run.n ? row(run, "quat_wb", i + 1, 4) : null;
    st.quat_wb = q0 === null ? null : (s === 0 || q1 === null ? q0 : slerp(q0, q1, s));
    return st;
  }
  // vehicle parts in the NED world frame (m)
  function vehicle(run, st) {
    if (!st || !st.pos_w || !st.quat_wb || !st.arm_angle) return null;
    var af = run.airframe, R = qmat(st.quat_wb), cog = st.cog || [0, 0, 0];
    var origin = sub(st.pos_w, matVec(R, cog));
    function w(pb) { return add(origin, matVec(R, pb)); }
    var arms = [], discs = [];
    for (var k = 0; k < 4; k++) {
      var h = af.hinge_b.slice(3 * k, 3 * k + 3), head = af.heading0[k] - st.arm_angle[k];
      var dir = [Math.cos(head), Math.sin(head), 0], L = af.arm_length[k];
      var motor = [h[0] + L * dir[0], h[1] + L * dir[1], h[2]];
      arms.push([w(h), w(motor)]);
      discs.push({ c: w([motor[0], motor[1], af.plane_z[k]]), cb: [motor[0], motor[1], af.plane_z[k]], r: af.rotor_radius[k] });
    }
    return { R: R, origin: origin, w: w, arms: arms, discs: discs, cog: st.pos_w };
  }

  // ---- camera: orbit (az from north towards east, el above the horizon) about a target (NED)
  var cam = {
    az: num("az", (VIEWS[H.view] || VIEWS.chase).az), el: num("el", (VIEWS[H.view] || VIEWS.chase).el),
    dist: num("dist", 0), fov: num("fov", 45), target: null,
    follow: H.follow !== undefined ? H.follow !== "0" : !H.target
  };
  if (H.target) { var tg = H.target.split(",").map(parseFloat); if (tg.length === 3 && tg.every(isFinite)) cam.target = tg; }
  var bounds = sceneBounds();
  if (!cam.target) cam.target = bounds.center;
  if (!(cam.dist > 0)) cam.dist = cam.follow ? 1.6 : Math.max(2.5, 1.3 * bounds.radius);
  function sceneBounds() {
    var lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    RUNS.forEach(function (run) {
      ["pos_w", "pos_ref"].forEach(function (k) {
        for (var i = 0; i < run.n; i++) {
          var p = row(run, k, i, 3); if (!p) continue;
          for (var j = 0; j < 3; j++) { lo[j] = Math.min(lo[j], p[j]); hi[j] = Math.max(hi[j], p[j]); }
        }
      });
    });
    if (!isFinite(lo[0])) { lo = [-1, -1, -1]; hi = [1, 1, 0]; }
    var c = mul(add(lo, hi), 0.5), r = 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
    return { lo: lo, hi: hi, center: c, radius: Math.max(r, 0.5) };
  }
  function basis(vp, target) {
    var az = cam.az * D2R, el = cam.el * D2R;
    var b = [Math.cos(el) * Math.cos(az), -Math.cos(el) * Math.sin(az), Math.sin(el)];
    var eye = add(toV(target), mul(b, cam.dist)), f = mul(b, -1);
    var r = [Math.sin(az), Math.cos(az), 0], u = cross(r, f);
    return { eye: eye, f: f, r: r, u: u, F: (vp.h / 2) / Math.tan(cam.fov * D2R / 2), vp: vp };
  }
  function project(B, pNED) {
    var d = sub(toV(pNED), B.eye), z = dot(d, B.f);
    if (z < 0.02) return null;
    return [B.vp.x + B.vp.w / 2 + B.F * dot(d, B.r) / z, B.vp.y + B.vp.h / 2 - B.F * dot(d, B.u) / z, z];
  }

  // ---- page
  var ui = H.ui !== "0";
  var canvas = document.getElementById("mq-view"), ctx = canvas.getContext("2d");
  var plotsDiv = document.getElementById("mq-plots"), controls = document.getElementById("mq-controls");
  var statusEl = document.getElementById("mq-status"), info = document.getElementById("mq-info");
  if (!ui) { controls.style.display = "none"; plotsDiv.style.display = "none"; info.style.display = "none"; document.body.style.margin = "0"; }
  var layout = H.layout || DATA.layout;
  var T_END = Math.max.apply(null, RUNS.map(function (r) { return r.n ? r.t[r.n - 1] : 0; }));
  var T_START = Math.min.apply(null, RUNS.map(function (r) { return r.n ? r.t[0] : 0; }));
  var time = Math.max(T_START, Math.min(T_END, num("t", T_START)));
  var playing = H.paused === undefined ? false : H.paused === "0";
  if (H.paused === undefined && H.t === undefined) playing = true;
  var speed = num("speed", 1);
  var channel = H.channel !== undefined ? parseInt(H.channel, 10) : bestChannel();
  function bestChannel() {
    var best = 0, bestRange = -1;
    for (var c = 0; c < 3; c++) {
      var lo = Infinity, hi = -Infinity;
      RUNS.forEach(function (run) { var a = run.f_true || []; for (var i = c; i < a.length; i += 3) { if (a[i] === null) continue; lo = Math.min(lo, a[i]); hi = Math.max(hi, a[i]); } });
      if (hi - lo > bestRange) { bestRange = hi - lo; best = c; }
    }
    return best;
  }
  var arrowScale = {};
  ["d_ext", "f_true", "est_f", "wind_w"].forEach(function (k) {
    var m = 0;
    RUNS.forEach(function (run) { (run[k] || []).forEach(function (v) { if (v !== null) m = Math.max(m, Math.abs(v)); }); });
    arrowScale[k] = m > 0 ? 0.35 / m : 0;
  });

  function viewports() {
    var W = canvas.width, Hh = canvas.height, n = layout === "side" ? RUNS.length : 1, out = [];
    for (var i = 0; i < n; i++) out.push({ x: Math.round(i * W / n), y: 0, w: Math.round(W / n), h: Hh, runs: layout === "side" ? [i] : RUNS.map(function (_, j) { return j; }) });
    return out;
  }
  function targetFor(vp) {
    if (!cam.follow) return cam.target;
    var st = stateAt(RUNS[vp.runs[0]], time);
    return st && st.pos_w ? st.pos_w : cam.target;
  }

  // ---- scene items for the painter's algorithm: {z (depth, m), draw(ctx)}
  function polyItem(items, B, pts, fill, stroke, bias) {
    var P = [], z = 0;
    for (var i = 0; i < pts.length; i++) { var p = project(B, pts[i]); if (!p) return; P.push(p); z += p[2]; }
    items.push({ z: z / P.length - (bias || 0), draw: function (c) {
      c.beginPath(); c.moveTo(P[0][0], P[0][1]);
      for (var i = 1; i < P.length; i++) c.lineTo(P[i][0], P[i][1]);
      c.closePath();
      if (fill) { c.fillStyle = fill; c.fill(); }
      if (stroke) { c.strokeStyle = stroke; c.lineWidth = 1; c.stroke(); }
    } });
  }
  function lineItem(items, B, a, b, color, width, dash, bias) {
    var p = project(B, a), q = project(B, b);
    if (!p || !q) return;
    items.push({ z: (p[2] + q[2]) / 2 - (bias || 0), draw: function (c) {
      c.beginPath(); c.moveTo(p[0], p[1]); c.lineTo(q[0], q[1]);
      c.strokeStyle = color; c.lineWidth = width; c.setLineDash(dash || []); c.stroke(); c.setLineDash([]);
    } });
  }
  function dotItem(items, B, a, radius, fill, ring, bias) {
    var p = project(B, a);
    if (!p) return;
    items.push({ z: p[2] - (bias || 0), draw: function (c) {
      c.beginPath(); c.arc(p[0], p[1], radius, 0, 2 * Math.PI);
      c.fillStyle = fill; c.fill();
      if (ring) { c.strokeStyle = ring; c.lineWidth = 1.5; c.stroke(); }
    } });
  }
  function arrowItem(items, B, a, v, color, dash) {
    var b = add(a, v), p = project(B, a), q = project(B, b);
    if (!p || !q || Math.hypot(q[0] - p[0], q[1] - p[1]) < 2) return;
    items.push({ z: Math.min(p[2], q[2]) - 0.01, draw: function (c) {
      var ang = Math.atan2(q[1] - p[1], q[0] - p[0]), hl = 8;
      c.strokeStyle = color; c.fillStyle = color; c.lineWidth = 2.5; c.setLineDash(dash || []);
      c.beginPath(); c.moveTo(p[0], p[1]); c.lineTo(q[0], q[1]); c.stroke(); c.setLineDash([]);
      c.beginPath(); c.moveTo(q[0], q[1]);
      c.lineTo(q[0] - hl * Math.cos(ang - 0.4), q[1] - hl * Math.sin(ang - 0.4));
      c.lineTo(q[0] - hl * Math.cos(ang + 0.4), q[1] - hl * Math.sin(ang + 0.4)); c.closePath(); c.fill();
    } });
  }
  var WALL_ALPHA = Math.max(0.05, Math.min(1, num("walls", 0.7))); // #walls=1: opaque
  var LIGHT = [0.35, -0.25, -0.9]; // NED direction towards the light (from above)
  function shade(base, normal, alpha) {
    var k = 0.55 + 0.45 * Math.abs(dot(normal, LIGHT) / Math.hypot(LIGHT[0], LIGHT[1], LIGHT[2]));
    return rgba(base.map(function (x) { return Math.round(x * k); }), alpha === undefined ? 1 : alpha);
  }
  // a box (NED): centre, axes (columns of a row-major 3x3), half sizes; faces facing the camera,
  // each cut into tiles of at most `tile` m so that depth sorting works near other objects
  function boxItems(items, B, c, ax, h, base, tile, bias, alpha) {
    var A = [[ax[0], ax[3], ax[6]], [ax[1], ax[4], ax[7]], [ax[2], ax[5], ax[8]]];
    for (var k = 0; k < 3; k++) for (var sgn = -1; sgn <= 1; sgn += 2) {
      var n = mul(A[k], sgn), fc = add(c, mul(n, h[k]));
      var nv = toV(n), eyeDir = sub(B.eye, toV(fc));
      if (dot(nv, eyeDir) <= 0) continue;
      var i = (k + 1) % 3, j = (k + 2) % 3, ni = Math.max(1, Math.ceil(2 * h[i] / tile)), nj = Math.max(1, Math.ceil(2 * h[j] / tile));
      var col = shade(base, n, alpha), edge = alpha === undefined ? col : null;
      for (var a = 0; a < ni; a++) for (var b = 0; b < nj; b++) {
        var u0 = -h[i] + 2 * h[i] * a / ni, u1 = -h[i] + 2 * h[i] * (a + 1) / ni;
        var v0 = -h[j] + 2 * h[j] * b / nj, v1 = -h[j] + 2 * h[j] * (b + 1) / nj;
        var P = function (u, v) { return add(fc, add(mul(A[i], u), mul(A[j], v))); };
        polyItem(items, B, [P(u0, v0), P(u1, v0), P(u1, v1), P(u0, v1)], col, edge, bias);
      }
      var E = function (u, v) { return add(fc, add(mul(A[i], u * h[i]), mul(A[j], v * h[j]))); };
      polyItem(items, B, [E(-1, -1), E(1, -1), E(1, 1), E(-1, 1)], null, "rgba(60,50,40,0.55)", (bias || 0) + 0.0005);
    }
  }
  function groundLines(B) {
    var gz = DATA.world.ground_z === null ? 0 : DATA.world.ground_z, step = 0.5;
    var lo = bounds.lo, hi = bounds.hi, m = 1.5;
    var x0 = Math.floor((lo[0] - m) / step) * step, x1 = Math.ceil((hi[0] + m) / step) * step;
    var y0 = Math.floor((lo[1] - m) / step) * step, y1 = Math.ceil((hi[1] + m) / step) * step;
    ctx.strokeStyle = "rgba(0,0,0,0.13)"; ctx.lineWidth = 1;
    function seg(a, b) { var p = project(B, a), q = project(B, b); if (!p || !q) return; ctx.beginPath(); ctx.moveTo(p[0], p[1]); ctx.lineTo(q[0], q[1]); ctx.stroke(); }
    for (var x = x0; x <= x1 + 1e-9; x += step) seg([x, y0, gz], [x, y1, gz]);
    for (var y = y0; y <= y1 + 1e-9; y += step) seg([x0, y, gz], [x1, y, gz]);
    ctx.strokeStyle = "rgba(200,40,40,0.6)"; ctx.lineWidth = 2; seg([x0, 0, gz], [x0 + 0.5, 0, gz]); // north
  }
  function pathItems(items, B, run, ri) {
    var color = RUN_COLORS[ri % RUN_COLORS.length], st = stateAt(run, time), last = st ? st.i : 0;
    var arc = 0;
    for (var i = 0; i + 1 < run.n; i++) {
      var a = row(run, "pos_ref", i, 3), b = row(run, "pos_ref", i + 1, 3);
      // the reference dashed by its arc length (5 cm on, 5 cm off): one segment per frame
      if (a && b) { var ds = Math.hypot(b[0] - a[0], b[1] - a[1], b[2] - a[2]); if (ds > 0 && Math.floor(arc / 0.05) % 2 === 0) lineItem(items, B, a, b, "rgba(90,90,90,0.8)", 1.5, null, -0.001); arc += ds; }
      var p = row(run, "pos_w", i, 3), q = row(run, "pos_w", i + 1, 3);
      if (p && q) lineItem(items, B, p, q, i < last ? color : rgba([150, 150, 150], 0.35), i < last ? 2 : 1, null, -0.001);
    }
  }
  function vehicleItems(items, B, run, ri) {
    var st = stateAt(run, time), V = vehicle(run, st);
    if (!V) return;
    var af = run.airframe, color = RUN_COLORS[ri % RUN_COLORS.length];
    var size = af.body_size, center = af.body_center;
    if (!(size[0] > 0 || size[1] > 0 || size[2] > 0)) {
      var hx = Math.max.apply(null, [0, 3, 6, 9].map(function (k) { return Math.abs(af.hinge_b[k]); }));
      var hy = Math.max.apply(null, [1, 4, 7, 10].map(function (k) { return Math.abs(af.hinge_b[k]); }));
      size = [2 * Math.max(hx, 0.02), 2 * Math.max(hy, 0.02), 0.03]; center = [0, 0, 0];
    }
    var R = V.R, Rcols = [R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8]];
    boxItems(items, B, V.w(center), Rcols, mul(size, 0.5), ri === 0 ? [110, 110, 120] : [90, 120, 190], 1, 0);
    var aw = Math.max(3, af.arm_width * B.F / cam.dist);
    V.arms.forEach(function (a) { lineItem(items, B, a[0], a[1], color, aw, null, 0.001); });
    var lo = af.rotor_speed_min, hi = af.rotor_speed_max;
    V.discs.forEach(function (d, k) {
      var w = st.rotor_speed ? st.rotor_speed[k] : lo, col = rampColor((w - lo) / Math.max(hi - lo, 1e-9));
      var pts = [];
      for (var m = 0; m < 32; m++) {
        var an = 2 * Math.PI * m / 32;
        pts.push(V.w([d.cb[0] + d.r * Math.cos(an), d.cb[1] + d.r * Math.sin(an), d.cb[2]]));
      }
      if (d.r > 0) polyItem(items, B, pts, rgba(col, 0.45), rgba(col, 0.95), 0.002);
      dotItem(items, B, d.c, 5, rgba(col, 1), null, 0.02);
    });
    dotItem(items, B, st.pos_w, 5, "#000000", "#ffffff", 0.03);
    var kinds = [["d_ext", "#d6336c", null], ["f_true", "#e8590c", null], ["est_f", "#0c8599", [6, 3]]];
    kinds.forEach(function (kd) {
      var v = st[kd[0]]; if (!v || !arrowScale[kd[0]]) return;
      arrowItem(items, B, st.pos_w, mul(matVec(R, v), arrowScale[kd[0]]), kd[1], kd[2]);
    });
    if (st.wind_w && arrowScale.wind_w) arrowItem(items, B, st.pos_w, mul(st.wind_w, arrowScale.wind_w), "#4263eb", [2, 3]);
  }
  function worldItems(items, B) {
    DATA.world.boxes.forEach(function (b) { boxItems(items, B, b.center, b.axes, b.half, [178, 160, 140], 0.25, 0, WALL_ALPHA); });
  }

  var lastRotors = [];
  function drawView() {
    ctx.fillStyle = "#f4f5f7"; ctx.fillRect(0, 0, canvas.width, canvas.height);
    lastRotors = RUNS.map(function () { return null; });
    viewports().forEach(function (vp) {
      var B = basis(vp, targetFor(vp));
      ctx.save(); ctx.beginPath(); ctx.rect(vp.x, vp.y, vp.w, vp.h); ctx.clip();
      groundLines(B);
      var items = [];
      worldItems(items, B);
      vp.runs.forEach(function (ri) { pathItems(items, B, RUNS[ri], ri); vehicleItems(items, B, RUNS[ri], ri); });
      items.sort(function (a, b) { return b.z - a.z; });
      items.forEach(function (it) { it.draw(ctx); });
      ctx.fillStyle = "#333"; ctx.font = "13px sans-serif";
      vp.runs.forEach(function (ri, k) {
        var run = RUNS[ri];
        ctx.fillStyle = RUN_COLORS[ri % RUN_COLORS.length];
        ctx.fillText(run.label + "  " + run.status, vp.x + 8, vp.y + 18 + 16 * k);
        lastRotors[ri] = rotorsIn(B, ri, time);
      });
      ctx.fillStyle = "#333"; ctx.fillText("t = " + time.toFixed(3) + " s", vp.x + 8, vp.y + vp.h - 10);
      ctx.restore();
    });
  }
  function rotorsIn(B, ri, t) {
    var V = vehicle(RUNS[ri], stateAt(RUNS[ri], t));
    if (!V) return null;
    return V.discs.map(function (d) { var p = project(B, d.c); return p ? [p[0], p[1]] : null; });
  }

  // ---- small signal plots
  var PLOTS = [
    { title: "position error |p - p_ref| (m)", series: function (run) { return run.pos_err ? [[run.pos_err, 1, 0, 1]] : []; } },
    { title: "arm angles (deg)", series: function (run) { return run.arm_angle ? [0, 1, 2, 3].map(function (k) { return [run.arm_angle, 4, k, 1 / D2R]; }) : []; } },
    { title: null, series: function (run) { var s = []; if (run.f_true) s.push([run.f_true, 3, channel, 1]); if (run.est_f) s.push([run.est_f, 3, channel, 1, [4, 3]]); return s; } },
    { title: null, series: function (run) {
      if (hasClearance()) return run.clearance_min ? [[run.clearance_min, 1, 0, 1000]] : [];
      return run.rotor_speed ? [0, 1, 2, 3].map(function (k) { return [run.rotor_speed, 4, k, 1]; }) : [];
    } }
  ];
  function hasClearance() { return RUNS.some(function (r) { return !!r.clearance_min; }); }
  function plotTitle(i) {
    if (i === 2) return "f (solid) vs f_hat (dashed), " + ["roll", "pitch", "yaw"][channel] + " (rad/s^2)";
    if (i === 3) return hasClearance() ? "clearance to the world (mm)" : "rotor speeds (rad/s)";
    return PLOTS[i].title;
  }
  function label(v) { var a = Math.abs(v); return a !== 0 && (a >= 1e4 || a < 1e-2) ? v.toExponential(1) : String(+v.toPrecision(3)); }
  var plotCanvases = [];
  function drawPlots() {
    if (!ui) return;
    plotCanvases.forEach(function (pc, i) {
      var c = pc.getContext("2d"), W = pc.width, Hh = pc.height, L = 44, Rr = 8, Tp = 18, Bt = 18;
      c.fillStyle = "#fff"; c.fillRect(0, 0, W, Hh);
      c.fillStyle = "#333"; c.font = "11px sans-serif"; c.fillText(plotTitle(i), 4, 12);
      var lo = Infinity, hi = -Infinity, all = [];
      RUNS.forEach(function (run, ri) { PLOTS[i].series(run).forEach(function (s) { all.push([run, ri, s]); }); });
      all.forEach(function (e) {
        var a = e[2][0], d = e[2][1], k = e[2][2], sc = e[2][3];
        for (var j = k; j < a.length; j += d) if (a[j] !== null) { lo = Math.min(lo, a[j] * sc); hi = Math.max(hi, a[j] * sc); }
      });
      if (!isFinite(lo)) return;
      if (hi - lo < 1e-9 * Math.max(1, Math.abs(hi))) { var pad = Math.max(0.5, 0.05 * Math.abs(hi)); hi += pad; lo -= pad; }
      var X = function (t) { return L + (W - L - Rr) * (t - T_START) / Math.max(T_END - T_START, 1e-9); };
      var Y = function (v) { return Tp + (Hh - Tp - Bt) * (1 - (v - lo) / (hi - lo)); };
      c.strokeStyle = "#ccc"; c.strokeRect(L, Tp, W - L - Rr, Hh - Tp - Bt);
      c.fillStyle = "#555"; c.fillText(label(hi), 2, Tp + 8); c.fillText(label(lo), 2, Hh - Bt);
      c.fillText(T_START.toFixed(1) + " s", L, Hh - 4); c.fillText(T_END.toFixed(1) + " s", W - Rr - 34, Hh - 4);
      all.forEach(function (e) {
        var run = e[0], ri = e[1], a = e[2][0], d = e[2][1], k = e[2][2], sc = e[2][3];
        c.strokeStyle = RUN_COLORS[ri % RUN_COLORS.length]; c.globalAlpha = d === 4 ? 0.45 + 0.15 * k : 1;
        c.lineWidth = 1.2; c.setLineDash(e[2][4] || []); c.beginPath();
        var pen = false;
        for (var j = 0; j < run.n; j++) {
          var v = a[j * d + k];
          if (v === null) { pen = false; continue; }
          if (pen) c.lineTo(X(run.t[j]), Y(v * sc)); else c.moveTo(X(run.t[j]), Y(v * sc));
          pen = true;
        }
        c.stroke(); c.setLineDash([]); c.globalAlpha = 1;
      });
      c.strokeStyle = "#e03131"; c.lineWidth = 1; c.beginPath(); c.moveTo(X(time), Tp); c.lineTo(X(time), Hh - Bt); c.stroke();
    });
  }

  // ---- controls
  var el = function (id) { return document.getElementById(id); };
  var playBtn = el("mq-play"), slider = el("mq-time"), tlabel = el("mq-tlabel");
  function setupControls() {
    slider.min = T_START; slider.max = T_END; slider.step = 1 / DATA.fps / 4; slider.value = time;
    playBtn.onclick = function () { if (!playing && time >= T_END) time = T_START; playing = !playing; last = null; dirty = true; };
    slider.oninput = function () { time = parseFloat(slider.value); dirty = true; };
    el("mq-speed").value = String(speed);
    el("mq-speed").onchange = function () { speed = parseFloat(this.value); };
    var vs = el("mq-viewsel");
    vs.onchange = function () { var v = VIEWS[this.value]; if (v) { cam.az = v.az; cam.el = v.el; } dirty = true; };
    el("mq-follow").checked = cam.follow;
    el("mq-follow").onchange = function () { if (!this.checked) cam.target = targetFor(viewports()[0]); cam.follow = this.checked; dirty = true; };
    var ls = el("mq-layout");
    ls.value = layout; ls.disabled = RUNS.length < 2;
    ls.onchange = function () { layout = this.value; dirty = true; };
    var cs = el("mq-channel");
    cs.value = String(channel);
    cs.onchange = function () { channel = parseInt(this.value, 10); dirty = true; };
    plotsDiv.innerHTML = "";
    for (var i = 0; i < PLOTS.length; i++) {
      var pc = document.createElement("canvas");
      pc.className = "mq-plot";
      pc.onclick = function (ev) {
        var r = this.getBoundingClientRect(), L = 44, Rr = 8;
        var u = (ev.clientX - r.left - L) / (r.width - L - Rr);
        time = Math.max(T_START, Math.min(T_END, T_START + u * (T_END - T_START))); dirty = true;
      };
      plotsDiv.appendChild(pc); plotCanvases.push(pc);
    }
    var legend = "<b>" + esc(DATA.title) + "</b> &nbsp; discs: rotor speed " + "<span style='color:" + rgba(RAMP[0], 1) + "'>min</span> &rarr; <span style='color:" + rgba(RAMP[2], 1) + "'>max</span>;" +
      " arrows at the CoG (body axes, roll/pitch/yaw channels): <span style='color:#d6336c'>d_ext</span>, <span style='color:#e8590c'>f</span>, <span style='color:#0c8599'>f_hat</span>" +
      (RUNS.some(function (r) { return !!r.wind_w; }) ? ", <span style='color:#4263eb'>wind</span>" : "") +
      "; dashed grey: reference. Drag: orbit, shift/right-drag: pan, wheel: zoom, space: play.";
    RUNS.forEach(function (r) { if (r.status_detail) legend += "<br>" + esc(r.label) + ": " + esc(r.status_detail); });
    info.innerHTML = legend;
  }
  function esc(s) { return String(s).replace(/[&<>"']/g, function (c) { return "&#" + c.charCodeAt(0) + ";"; }); }

  // mouse: orbit, pan, zoom
  var drag = null;
  canvas.addEventListener("contextmenu", function (e) { e.preventDefault(); });
  canvas.addEventListener("pointerdown", function (e) { drag = { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey }; });
  window.addEventListener("pointerup", function () { drag = null; });
  window.addEventListener("pointermove", function (e) {
    if (!drag) return;
    var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      var B = basis(viewports()[0], targetFor(viewports()[0])), s = cam.dist / B.F;
      var mv = add(mul(B.r, -dx * s), mul(B.u, dy * s));
      cam.target = add(targetFor(viewports()[0]), toV(mv)); cam.follow = false;
      if (ui) el("mq-follow").checked = false;
    } else {
      cam.az = (cam.az - 0.4 * dx) % 360; cam.el = Math.max(-89, Math.min(90, cam.el + 0.4 * dy));
    }
    dirty = true;
  });
  canvas.addEventListener("wheel", function (e) { e.preventDefault(); cam.dist *= Math.exp(0.001 * e.deltaY); dirty = true; }, { passive: false });
  window.addEventListener("keydown", function (e) {
    if (e.code === "Space") { e.preventDefault(); playBtn.onclick(); }
    if (e.code === "ArrowRight") { time = Math.min(T_END, time + 1 / DATA.fps); dirty = true; }
    if (e.code === "ArrowLeft") { time = Math.max(T_START, time - 1 / DATA.fps); dirty = true; }
  });

  function resize() {
    var W = Math.max(200, window.innerWidth - (ui ? 16 : 0));
    var Hh = ui ? Math.max(260, window.innerHeight - 250) : window.innerHeight;
    var fixed = (H.size || "").split("x").map(parseFloat); // #size=WxH: a fixed canvas (tests)
    if (fixed.length === 2 && fixed[0] > 0 && fixed[1] > 0) { W = fixed[0]; Hh = fixed[1]; }
    canvas.width = W; canvas.height = Hh;
    canvas.style.width = W + "px"; canvas.style.height = Hh + "px";
    plotCanvases.forEach(function (pc) { pc.width = Math.floor((W - 12) / PLOTS.length); pc.height = 130; });
    dirty = true;
  }
  function status() {
    if (!statusEl) return;
    var r = canvas.getBoundingClientRect();
    statusEl.textContent = JSON.stringify({
      ready: true, errors: errors, t: time, playing: playing, layout: layout,
      canvas: [r.left, r.top, canvas.width, canvas.height],
      camera: { az: cam.az, el: cam.el, dist: cam.dist, fov: cam.fov, follow: cam.follow, target: cam.target },
      frames: RUNS.map(function (run) { var s = stateAt(run, time); return s ? s.i : null; }),
      rotors: lastRotors.map(function (rs) { return rs && rs.map(function (p) { return p && [p[0] + r.left, p[1] + r.top]; }); })
    });
  }
  var dirty = true, last = null;
  function draw() {
    drawView(); drawPlots();
    if (ui) { slider.value = time; tlabel.textContent = time.toFixed(2) + " / " + T_END.toFixed(2) + " s"; playBtn.textContent = playing ? "pause" : "play"; }
    status(); dirty = false;
  }
  function tick(now) {
    if (playing) {
      if (last !== null) time += (now - last) / 1000 * speed;
      if (time >= T_END) { time = T_END; playing = false; }
      dirty = true;
    }
    last = now;
    if (dirty) draw();
    window.requestAnimationFrame(tick);
  }

  window.morphquadReplay = {
    payload: DATA,
    state: function (ri, t) { return stateAt(RUNS[ri], t); },
    project: function (ri, t) { // page pixel coordinates of run ri's rotor centres at time t
      var r = canvas.getBoundingClientRect(), out = null;
      viewports().forEach(function (vp) {
        if (vp.runs.indexOf(ri) < 0 || out) return;
        var rs = rotorsIn(basis(vp, targetFor(vp)), ri, t);
        out = rs && rs.map(function (p) { return p && [p[0] + r.left, p[1] + r.top]; });
      });
      return out;
    },
    seek: function (t) { time = Math.max(T_START, Math.min(T_END, t)); draw(); },
    camera: cam
  };
  setupControls();
  resize();
  window.addEventListener("resize", function () { resize(); draw(); });
  draw();
  window.requestAnimationFrame(tick);
})();
