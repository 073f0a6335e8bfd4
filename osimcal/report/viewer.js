// osimcal's 3D view of a calibrated model: its meshes, skeleton and markers posed over a trial,
// with the measured markers beside the model's. Inlined in report.html (nothing fetched);
// the data come from the page's JSON element with id "osimcal-scene"
// (see osimcal/report/scene.py). WebGL 1; without WebGL, the skeleton and markers on a 2D canvas.
(function () {
  "use strict";
  const host = document.getElementById("osimcal-viewer");
  const source = document.getElementById("osimcal-scene");
  if (!host || !source) return;
  const data = JSON.parse(source.textContent);
  const canvas = host.querySelector("canvas");
  const select = host.querySelector("select");
  const slider = host.querySelector("input[type=range]");
  const play = host.querySelector("button");
  const clock = host.querySelector(".time");
  const note = host.querySelector(".note");
  const toggles = {};
  host.querySelectorAll("input[type=checkbox]").forEach((box) => { toggles[box.name] = box; });
  const BACKGROUND = [0.118, 0.165, 0.22];
  const MODEL = [1.0, 0.31, 0.71], MEASURED = [0.16, 0.47, 1.0], BONE = [0.95, 0.85, 0.35], ERROR = [0.8, 0.8, 0.8];

  function decode(text, Type) {
    const bytes = Uint8Array.from(atob(text), (c) => c.charCodeAt(0));
    return new Type(bytes.buffer);
  }

  // ---- small matrix helpers (column-major 4x4, as WebGL wants them) ----
  function multiply(a, b) {
    const out = new Float32Array(16);
    for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
      let s = 0;
      for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
      out[c * 4 + r] = s;
    }
    return out;
  }
  function perspective(fov, aspect, near, far) {
    const f = 1 / Math.tan(fov / 2), nf = 1 / (near - far);
    return new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * nf, -1, 0, 0, 2 * far * near * nf, 0]);
  }
  function lookAt(eye, target) {
    const z = normalise([eye[0] - target[0], eye[1] - target[1], eye[2] - target[2]]);
    const x = normalise(cross([0, 1, 0], z)), y = cross(z, x);
    return new Float32Array([x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0,
      -dot(x, eye), -dot(y, eye), -dot(z, eye), 1]);
  }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function normalise(v) { const n = Math.hypot(v[0], v[1], v[2]) || 1; return [v[0] / n, v[1] / n, v[2] / n]; }

  // ---- the trials: decoded once ----
  const entries = [];
  data.scenes.forEach((scene, s) => scene.trials.forEach((trial) => {
    entries.push({ scene: s, trial: trial, times: decode(trial.times, Float32Array), bodies: decode(trial.bodies, Float32Array),
      model: decode(trial.model_markers, Float32Array), skeleton: decode(trial.skeleton, Float32Array),
      measured: trial.measured ? decode(trial.measured, Float32Array) : null });
    const option = document.createElement("option");
    option.textContent = (data.scenes.length > 1 ? scene.calibration + ": " : "") + trial.name;
    option.value = String(entries.length - 1);
    select.appendChild(option);
  }));
  if (!entries.length) return;

  function finitePoints(array, frame, count) {
    const out = [];
    for (let i = 0; i < count; i++) {
      const o = (frame * count + i) * 3, p = [array[o], array[o + 1], array[o + 2]];
      out.push(isFinite(p[0]) && isFinite(p[1]) && isFinite(p[2]) ? p : null);
    }
    return out;
  }
  function framePoints(entry, frame) {
    const scene = data.scenes[entry.scene];
    const model = finitePoints(entry.model, frame, scene.marker_names.length);
    const measured = entry.measured ? finitePoints(entry.measured, frame, entry.trial.measured_names.length) : [];
    const bones = finitePoints(entry.skeleton, frame, entry.trial.segments * 2);
    const errors = [];
    if (entry.measured) {
      const index = {};
      entry.trial.measured_names.forEach((n, i) => { index[n] = i; });
      scene.marker_names.forEach((n, i) => {
        const j = index[n];
        if (j !== undefined && model[i] && measured[j]) errors.push(model[i], measured[j]);
      });
    }
    return { model: model.filter(Boolean), measured: measured.filter(Boolean), bones: bones, errors: errors };
  }
  function bounds(entry) {
    // the whole trial's box (floor, grid), each frame's centre (the camera follows the subject)
    // and the largest one-frame size (the camera's distance)
    let lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity], size = 0.5;
    const centres = [];
    for (let f = 0; f < entry.trial.frames; f++) {
      const points = framePoints(entry, f), flo = [Infinity, Infinity, Infinity], fhi = [-Infinity, -Infinity, -Infinity];
      points.bones.concat(points.model).forEach((p) => {
        if (!p) return;
        for (let k = 0; k < 3; k++) {
          lo[k] = Math.min(lo[k], p[k]); hi[k] = Math.max(hi[k], p[k]); flo[k] = Math.min(flo[k], p[k]); fhi[k] = Math.max(fhi[k], p[k]);
        }
      });
      centres.push(isFinite(flo[0]) ? [0, 1, 2].map((k) => (flo[k] + fhi[k]) / 2) : null);
      if (isFinite(flo[0])) size = Math.max(size, Math.hypot(fhi[0] - flo[0], fhi[1] - flo[1], fhi[2] - flo[2]) / 2);
    }
    const centre = [0, 1, 2].map((k) => (lo[k] + hi[k]) / 2);
    return { centre: centre, centres: centres.map((c) => c || centre), size: size, floor: lo[1],
      radius: Math.max(0.5, Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) / 2) };
  }

  // ---- camera: orbit (drag), zoom (wheel), pan (shift-drag) ----
  const view = { yaw: 0.6, pitch: 0.15, distance: 3, offset: [0, 0, 0], entry: 0, frame: 0, playing: false, box: null };
  function target() {
    const c = view.box.centres[view.frame];
    return [c[0] + view.offset[0], view.box.centre[1] + view.offset[1], c[2] + view.offset[2]];
  }
  function camera() {
    const aspect = canvas.width / canvas.height, at = target();
    const eye = [at[0] + view.distance * Math.cos(view.pitch) * Math.sin(view.yaw),
      at[1] + view.distance * Math.sin(view.pitch),
      at[2] + view.distance * Math.cos(view.pitch) * Math.cos(view.yaw)];
    return { matrix: multiply(perspective(0.6, aspect, 0.05, 100), lookAt(eye, at)), eye: eye, target: at };
  }
  let drag = null;
  canvas.addEventListener("mousedown", (e) => { drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 2 }; e.preventDefault(); });
  window.addEventListener("mouseup", () => { drag = null; });
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  window.addEventListener("mousemove", (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      const s = view.distance / canvas.height;
      view.offset[0] -= s * dx * Math.cos(view.yaw); view.offset[2] += s * dx * Math.sin(view.yaw); view.offset[1] += s * dy;
    } else {
      view.yaw -= dx * 0.01; view.pitch = Math.max(-1.5, Math.min(1.5, view.pitch + dy * 0.01));
    }
    draw();
  });
  canvas.addEventListener("wheel", (e) => { view.distance *= Math.exp(e.deltaY * 0.001); e.preventDefault(); draw(); }, { passive: false });

  // ---- WebGL ----
  const gl = canvas.getContext("webgl", { preserveDrawingBuffer: true, antialias: true });
  let programs = null, meshBuffers = [];
  function compile(vs, fs) {
    const program = gl.createProgram();
    [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]].forEach(([type, text]) => {
      const shader = gl.createShader(type);
      gl.shaderSource(shader, text); gl.compileShader(shader); gl.attachShader(program, shader);
    });
    gl.linkProgram(program);
    return program;
  }
  if (gl) {
    programs = {
      mesh: compile("attribute vec3 p; attribute vec3 n; uniform mat4 VP; uniform mat4 M; varying vec3 vn;" +
        "void main() { vn = mat3(M) * n; gl_Position = VP * M * vec4(p, 1.0); }",
        "precision mediump float; varying vec3 vn; uniform vec3 color; uniform vec3 light;" +
        "void main() { float d = abs(dot(normalize(vn), light)); gl_FragColor = vec4(color * (0.35 + 0.65 * d), 1.0); }"),
      flat: compile("attribute vec3 p; uniform mat4 VP; uniform float size; void main() { gl_Position = VP * vec4(p, 1.0); gl_PointSize = size; }",
        "precision mediump float; uniform vec3 color; uniform bool round;" +
        "void main() { if (round) { vec2 c = gl_PointCoord - 0.5; if (dot(c, c) > 0.25) discard; } gl_FragColor = vec4(color, 1.0); }"),
    };
  }
  function meshesOf(sceneIndex) {
    // flat-shaded triangles per mesh (positions and face normals), built once per calibration
    if (meshBuffers[sceneIndex]) return meshBuffers[sceneIndex];
    meshBuffers[sceneIndex] = data.scenes[sceneIndex].meshes.map((mesh) => {
      const v = decode(mesh.vertices, Float32Array), f = decode(mesh.faces, Uint32Array);
      const position = new Float32Array(f.length * 3), normal = new Float32Array(f.length * 3);
      for (let t = 0; t < f.length; t += 3) {
        const a = [v[3 * f[t]], v[3 * f[t] + 1], v[3 * f[t] + 2]], b = [v[3 * f[t + 1]], v[3 * f[t + 1] + 1], v[3 * f[t + 1] + 2]],
          c = [v[3 * f[t + 2]], v[3 * f[t + 2] + 1], v[3 * f[t + 2] + 2]];
        const nrm = normalise(cross([b[0] - a[0], b[1] - a[1], b[2] - a[2]], [c[0] - a[0], c[1] - a[1], c[2] - a[2]]));
        [a, b, c].forEach((p, k) => { position.set(p, 3 * (t + k)); normal.set(nrm, 3 * (t + k)); });
      }
      const buffers = { body: mesh.body, color: mesh.color, count: f.length, position: gl.createBuffer(), normal: gl.createBuffer() };
      gl.bindBuffer(gl.ARRAY_BUFFER, buffers.position); gl.bufferData(gl.ARRAY_BUFFER, position, gl.STATIC_DRAW);
      gl.bindBuffer(gl.ARRAY_BUFFER, buffers.normal); gl.bufferData(gl.ARRAY_BUFFER, normal, gl.STATIC_DRAW);
      return buffers;
    });
    return meshBuffers[sceneIndex];
  }
  const scratch = gl ? gl.createBuffer() : null;
  function drawFlat(points, mode, color, size, matrix) {
    if (!points.length) return;
    const program = programs.flat;
    gl.useProgram(program);
    gl.bindBuffer(gl.ARRAY_BUFFER, scratch);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(points.flat()), gl.DYNAMIC_DRAW);
    const p = gl.getAttribLocation(program, "p");
    gl.enableVertexAttribArray(p); gl.vertexAttribPointer(p, 3, gl.FLOAT, false, 0, 0);
    gl.uniformMatrix4fv(gl.getUniformLocation(program, "VP"), false, matrix);
    gl.uniform3fv(gl.getUniformLocation(program, "color"), color);
    gl.uniform1f(gl.getUniformLocation(program, "size"), size);
    gl.uniform1i(gl.getUniformLocation(program, "round"), mode === gl.POINTS ? 1 : 0);
    gl.drawArrays(mode, 0, points.length);
  }
  function bodyMatrix(entry, frame, body) {
    const B = data.scenes[entry.scene].bodies, o = (frame * B + body) * 12, m = entry.bodies;
    return new Float32Array([m[o], m[o + 1], m[o + 2], 0, m[o + 3], m[o + 4], m[o + 5], 0, m[o + 6], m[o + 7], m[o + 8], 0,
      m[o + 9], m[o + 10], m[o + 11], 1]);
  }
  function floorLines() {
    const lines = [], y = view.box.floor, c = view.box.centre, r = Math.ceil(view.box.radius * 1.5);
    for (let k = -r; k <= r; k += 0.5) {
      lines.push([c[0] + k, y, c[2] - r], [c[0] + k, y, c[2] + r], [c[0] - r, y, c[2] + k], [c[0] + r, y, c[2] + k]);
    }
    return lines;
  }
  function drawGL(entry, points) {
    gl.viewport(0, 0, canvas.width, canvas.height);
    gl.clearColor(BACKGROUND[0], BACKGROUND[1], BACKGROUND[2], 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    const cam = camera();
    drawFlat(floorLines(), gl.LINES, [0.3, 0.36, 0.42], 1, cam.matrix);
    if (toggles.meshes.checked) {
      const program = programs.mesh;
      gl.useProgram(program);
      gl.uniformMatrix4fv(gl.getUniformLocation(program, "VP"), false, cam.matrix);
      gl.uniform3fv(gl.getUniformLocation(program, "light"), normalise([cam.eye[0] - cam.target[0], cam.eye[1] - cam.target[1] + 1, cam.eye[2] - cam.target[2]]));
      const p = gl.getAttribLocation(program, "p"), n = gl.getAttribLocation(program, "n");
      meshesOf(entry.scene).forEach((mesh) => {
        gl.uniformMatrix4fv(gl.getUniformLocation(program, "M"), false, bodyMatrix(entry, view.frame, mesh.body));
        gl.uniform3fv(gl.getUniformLocation(program, "color"), mesh.color);
        gl.bindBuffer(gl.ARRAY_BUFFER, mesh.position); gl.enableVertexAttribArray(p); gl.vertexAttribPointer(p, 3, gl.FLOAT, false, 0, 0);
        gl.bindBuffer(gl.ARRAY_BUFFER, mesh.normal); gl.enableVertexAttribArray(n); gl.vertexAttribPointer(n, 3, gl.FLOAT, false, 0, 0);
        gl.drawArrays(gl.TRIANGLES, 0, mesh.count);
      });
      gl.disableVertexAttribArray(n);
    }
    gl.disable(gl.DEPTH_TEST);  // skeleton and markers stay visible through the bones
    if (toggles.skeleton.checked) drawFlat(points.bones.filter(Boolean), gl.LINES, BONE, 1, cam.matrix);
    if (toggles.errors.checked) drawFlat(points.errors, gl.LINES, ERROR, 1, cam.matrix);
    if (toggles.model.checked) drawFlat(points.model, gl.POINTS, MODEL, 10, cam.matrix);
    if (toggles.measured.checked) drawFlat(points.measured, gl.POINTS, MEASURED, 6, cam.matrix);
  }
  function draw2D(entry, points) {
    // no WebGL: the same camera, projected by hand, on a 2D canvas
    const ctx = canvas.getContext("2d"), m = camera().matrix;
    ctx.fillStyle = "rgb(30, 42, 56)"; ctx.fillRect(0, 0, canvas.width, canvas.height);
    function project(p) {
      const x = m[0] * p[0] + m[4] * p[1] + m[8] * p[2] + m[12], y = m[1] * p[0] + m[5] * p[1] + m[9] * p[2] + m[13],
        w = m[3] * p[0] + m[7] * p[1] + m[11] * p[2] + m[15];
      return [(x / w + 1) * canvas.width / 2, (1 - y / w) * canvas.height / 2];
    }
    function colour(c) { return "rgb(" + c.map((v) => Math.round(255 * v)).join(",") + ")"; }
    function lines(list, c) {
      ctx.strokeStyle = colour(c); ctx.beginPath();
      for (let i = 0; i + 1 < list.length; i += 2) {
        if (!list[i] || !list[i + 1]) continue;
        const a = project(list[i]), b = project(list[i + 1]); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
      }
      ctx.stroke();
    }
    function dots(list, c, r) { ctx.fillStyle = colour(c); list.forEach((p) => { const q = project(p); ctx.beginPath(); ctx.arc(q[0], q[1], r, 0, 6.3); ctx.fill(); }); }
    lines(floorLines(), [0.3, 0.36, 0.42]);
    if (toggles.skeleton.checked) lines(points.bones, BONE);
    if (toggles.errors.checked) lines(points.errors, ERROR);
    if (toggles.model.checked) dots(points.model, MODEL, 5);
    if (toggles.measured.checked) dots(points.measured, MEASURED, 3);
  }
  function frameText(trial, f) {
    // the frame's row of the IK motion (.mot, .sto), and how many of its frames the view shows
    if (!trial.rows) return "frame " + (f + 1) + " of " + trial.frames;
    const shown = trial.frames < trial.motion_frames ? "; " + trial.frames + " of them shown" : "";
    return "frame " + (trial.rows[f] + 1) + " of " + trial.motion_frames + shown;
  }
  function draw() {
    const entry = entries[view.entry];
    const points = framePoints(entry, view.frame);
    if (gl) drawGL(entry, points); else draw2D(entry, points);
    clock.textContent = "t = " + entry.times[view.frame].toFixed(3) + " s (" + frameText(entry.trial, view.frame) + ")";
  }
  function choose(index) {
    view.entry = index; view.frame = 0;
    const entry = entries[index];
    view.box = bounds(entry); view.offset = [0, 0, 0]; view.distance = 1.3 * view.box.size / Math.tan(0.3);
    slider.max = String(entry.trial.frames - 1); slider.value = "0";
    const messages = [];
    if (!gl) messages.push("WebGL is not available in this browser: skeleton and markers only.");
    if (!data.scenes[entry.scene].meshes.length) messages.push("No meshes were found for this model: skeleton and markers only.");
    if (!entry.measured) messages.push("The measured trial was not found: the model's markers only.");
    note.textContent = messages.join(" ");
    draw();
  }
  function resize() {
    canvas.width = Math.max(320, Math.round(host.clientWidth)); canvas.height = Math.round(Math.min(560, canvas.width * 0.6));
  }
  select.addEventListener("change", () => choose(Number(select.value)));
  slider.addEventListener("input", () => { view.frame = Number(slider.value); draw(); });
  Object.values(toggles).forEach((box) => box.addEventListener("change", draw));
  let last = null, playhead = 0;
  function step(now) {
    // real-time playback: the frame whose time was last passed, back to the start at the end
    if (!view.playing) return;
    const entry = entries[view.entry], t = entry.times, n = entry.trial.frames;
    if (last !== null) playhead += (now - last) / 1000;
    last = now;
    if (playhead > t[n - 1]) playhead = t[0];
    let f = 0;
    while (f + 1 < n && t[f + 1] <= playhead) f++;
    if (f !== view.frame) { view.frame = f; slider.value = String(f); draw(); }
    requestAnimationFrame(step);
  }
  play.addEventListener("click", () => {
    view.playing = !view.playing; play.textContent = view.playing ? "pause" : "play";
    last = null; playhead = entries[view.entry].times[view.frame];
    if (view.playing) requestAnimationFrame(step);
  });
  window.addEventListener("resize", () => { resize(); draw(); });
  resize();
  choose(0);
})();
