// Sightline flight replay: the scene in three.js (world frame, z up, metres), the camera image
// on a 2D canvas, the timeline and the step's figures. The flight is the JSON of
// <script id="flight"> (written by src/sim/replay.cpp). Test hooks (docs/replay.md): the URL
// hash #step=K opens step K, #play starts playing, and window.sightlineReplay.summary() counts
// what the scene holds (also written, once drawn, into #test-summary).
(function () {
  'use strict';
  const F = JSON.parse(document.getElementById('flight').textContent);
  const S = F.steps;
  const n = S.n;
  const $ = (id) => document.getElementById(id);
  const v3 = (a) => new THREE.Vector3(a[0], a[1], a[2]);
  const colors = { box: 0x8a939c, ellipsoid: 0xff9f1c, vehicle: 0x1f5fbf, path: 0x1f5fbf, plan: 0x2ca02c,
                   cube: 0xd62728, goal: 0x9467bd, target: 0x111111 };

  // ---- the 3D scene
  const view = $('view3d');
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  view.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf4f6f8);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8899aa, 2.5));
  const sun = new THREE.DirectionalLight(0xffffff, 1.5);
  sun.position.set(3, -5, 10);
  scene.add(sun);
  const grid = new THREE.GridHelper(40, 40, 0xaab3bc, 0xd5dbe0);
  grid.rotation.x = Math.PI / 2;  // the xy plane: the ground
  scene.add(grid);

  function add(object, kind) {
    object.userData.kind = kind;
    scene.add(object);
    return object;
  }
  const lit = (color, opacity) => new THREE.MeshStandardMaterial({
    color, roughness: 0.8, transparent: opacity < 1, opacity, depthWrite: opacity >= 1 });
  const unitSphere = new THREE.SphereGeometry(1, 32, 16);
  const ellipsoid = (axes) => {
    const m = new THREE.Mesh(unitSphere, lit(colors.ellipsoid, 0.12));
    m.scale.set(axes[0], axes[1], axes[2]);
    return m;
  };
  function line(points, color, opacity) {
    const geometry = new THREE.BufferGeometry().setFromPoints(points);
    return new THREE.Line(geometry, new THREE.LineBasicMaterial({ color, transparent: opacity < 1, opacity }));
  }

  for (const b of F.boxes) {
    const box = add(new THREE.Mesh(new THREE.BoxGeometry(b.s[0], b.s[1], b.s[2]), lit(colors.box, 1)), 'box');
    box.position.copy(v3(b.c));
    add(ellipsoid(b.e), 'ellipsoid').position.copy(v3(b.c));
  }

  // The target (an AprilTag): a chequered square facing -x.
  const tagCanvas = document.createElement('canvas');
  tagCanvas.width = tagCanvas.height = 8;
  const tg = tagCanvas.getContext('2d');
  for (let i = 0; i < 64; ++i) {
    const edge = i % 8 === 0 || i % 8 === 7 || i < 8 || i >= 56;
    tg.fillStyle = edge || ((i * 7919) % 5 < 2) ? '#000' : '#fff';
    tg.fillRect(i % 8, Math.floor(i / 8), 1, 1);
  }
  const tagTexture = new THREE.CanvasTexture(tagCanvas);
  tagTexture.magFilter = THREE.NearestFilter;
  const target = add(new THREE.Mesh(new THREE.PlaneGeometry(F.target.size, F.target.size),
    new THREE.MeshBasicMaterial({ map: tagTexture, side: THREE.DoubleSide })), 'target');
  target.position.copy(v3(F.target.p));
  target.rotation.y = -Math.PI / 2;  // the plane's normal (+z) onto -x

  const goals = F.goals.map((g) => {
    const m = add(new THREE.Mesh(new THREE.SphereGeometry(0.08, 16, 8), lit(colors.goal, 1)), 'goal');
    m.position.copy(v3(g.p));
    return m;
  });

  // The vehicle: arms, body, a nose towards body x (the camera's side), the collision body.
  const vehicle = add(new THREE.Group(), 'vehicle');
  const dark = lit(0x333a40, 1);
  for (const angle of [Math.PI / 6, Math.PI / 2, 5 * Math.PI / 6]) {
    const arm = new THREE.Mesh(new THREE.BoxGeometry(0.43, 0.02, 0.015), dark);
    arm.rotation.z = angle;
    vehicle.add(arm);
  }
  vehicle.add(new THREE.Mesh(new THREE.BoxGeometry(0.12, 0.1, 0.05), lit(colors.vehicle, 1)));
  const nose = new THREE.Mesh(new THREE.ConeGeometry(0.03, 0.12, 12), lit(0xd62728, 1));
  nose.rotation.z = -Math.PI / 2;  // the cone's +y axis onto body x
  nose.position.x = 0.12;
  vehicle.add(nose);
  const hull = new THREE.MeshBasicMaterial({ color: colors.vehicle, wireframe: true, transparent: true, opacity: 0.35 });
  const B = F.body;
  if (B.shape === 'sphere') {
    vehicle.add(new THREE.Mesh(new THREE.SphereGeometry(B.radius, 24, 12), hull));
  } else {  // the firefly's collision model: the central box and the rotor discs
    vehicle.add(new THREE.Mesh(new THREE.BoxGeometry(B.box[0], B.box[1], B.box[2]), hull));
    for (let i = 0; i < B.rotors; ++i) {
      const a = B.rotor0 + 2 * Math.PI * i / B.rotors;
      const disc = new THREE.Mesh(new THREE.CylinderGeometry(B.rotor_radius, B.rotor_radius, B.rotor_thickness, 24),
        hull);
      disc.rotation.x = Math.PI / 2;  // the cylinder's y axis onto body z
      disc.position.set(B.arm * Math.cos(a), B.arm * Math.sin(a), B.rotor_height);
      vehicle.add(disc);
    }
  }

  // The flown path: all of it faint, the part up to the step strong.
  const path = S.p.map(v3);
  add(line(path, colors.path, 0.35), 'path');
  const flown = add(line(path, colors.path, 1), 'path');
  const sight = add(line([new THREE.Vector3(), v3(F.target.p)], 0x555555, 0.35), 'line_of_sight');

  // The planned horizon: a line through the nodes and a dot at each.
  const nodes = S.plan ? S.plan[0].length : 0;
  const planGeometry = new THREE.BufferGeometry();
  planGeometry.setAttribute('position', new THREE.Float32BufferAttribute(new Float32Array(3 * Math.max(nodes, 1)), 3));
  const plan = add(new THREE.Line(planGeometry, new THREE.LineBasicMaterial({ color: colors.plan })), 'horizon');
  const planDots = add(new THREE.Points(planGeometry, new THREE.PointsMaterial({ color: colors.plan, size: 0.07 })),
    'horizon_points');

  // The moving cube, its ellipsoid (that of its spawn's velocity), and its path: one line per
  // cube, so that one cube's path does not join the next's.
  const spawnOf = (k) => {  // index of the cube present at step k, or -1
    let i = -1;
    for (let j = 0; j < F.spawns.length; ++j) if (S.t[k] >= F.spawns[j].t - 1e-9) i = j;
    return S.cube[k] ? i : -1;
  };
  const spawnAt = S.t.map((_, k) => spawnOf(k));
  const cubeSize = F.spawns.length ? F.spawns[0].size : 0.2;
  const cube = add(new THREE.Mesh(new THREE.BoxGeometry(cubeSize, cubeSize, cubeSize), lit(colors.cube, 1)), 'cube');
  const cubeEllipsoids = F.spawns.map((sp) => add(ellipsoid(sp.e), 'ellipsoid'));
  F.spawns.forEach((_, i) => {
    const points = [];
    for (let k = 0; k < n; ++k) if (spawnAt[k] === i) points.push(v3(S.cube[k]));
    if (points.length > 1) add(line(points, colors.cube, 0.5), 'cube_path');
  });

  // A failure: a red octahedron where the vehicle was at its last step before it.
  if (F.failure !== 'none') {
    let k = n - 1;
    while (k > 0 && F.failure_time !== null && S.t[k] > F.failure_time + 1e-9) --k;
    add(new THREE.Mesh(new THREE.OctahedronGeometry(0.25), lit(0xd62728, 0.8)), 'failure').position.copy(path[k]);
  }

  // ---- the view: orbit about the scene's centre (drag), zoom (wheel)
  const camera = new THREE.PerspectiveCamera(45, 1, 0.05, 1000);
  camera.up.set(0, 0, 1);
  const bounds = new THREE.Box3().setFromPoints(path.concat(F.boxes.map((b) => v3(b.c)), goals.map((g) => g.position),
    [target.position]));
  const orbit = { centre: bounds.getCenter(new THREE.Vector3()), azimuth: -1.9, elevation: 0.45,
                  distance: Math.max(4, 1.3 * bounds.getSize(new THREE.Vector3()).length()) };
  function placeCamera() {
    const c = Math.cos(orbit.elevation);
    camera.position.set(orbit.centre.x + orbit.distance * c * Math.cos(orbit.azimuth),
      orbit.centre.y + orbit.distance * c * Math.sin(orbit.azimuth),
      orbit.centre.z + orbit.distance * Math.sin(orbit.elevation));
    camera.lookAt(orbit.centre);
  }
  let drag = null;
  view.addEventListener('pointerdown', (e) => {
    drag = { x: e.clientX, y: e.clientY };
    view.setPointerCapture(e.pointerId);
  });
  view.addEventListener('pointerup', () => { drag = null; });
  view.addEventListener('pointermove', (e) => {
    if (!drag) return;
    orbit.azimuth -= 0.01 * (e.clientX - drag.x);
    orbit.elevation = Math.min(1.5, Math.max(-0.2, orbit.elevation + 0.01 * (e.clientY - drag.y)));
    drag = { x: e.clientX, y: e.clientY };
    draw();
  });
  view.addEventListener('wheel', (e) => {
    e.preventDefault();
    orbit.distance = Math.min(200, Math.max(0.5, orbit.distance * Math.exp(0.001 * e.deltaY)));
    draw();
  }, { passive: false });

  // ---- the camera image: the target's track, the image centre, the current point
  const image = $('image');
  const ctx = image.getContext('2d');
  const cam = F.camera;
  image.width = cam.cols;
  image.height = cam.rows;
  function drawImage(k) {
    ctx.fillStyle = '#20262c';
    ctx.fillRect(0, 0, cam.cols, cam.rows);
    ctx.strokeStyle = '#8a939c';
    ctx.lineWidth = 1;
    ctx.beginPath();
    ctx.moveTo(cam.cx - 15, cam.cy); ctx.lineTo(cam.cx + 15, cam.cy);
    ctx.moveTo(cam.cx, cam.cy - 15); ctx.lineTo(cam.cx, cam.cy + 15);
    ctx.stroke();
    ctx.strokeStyle = 'rgba(255, 159, 28, 0.8)';
    ctx.lineWidth = 2;
    ctx.beginPath();
    let pen = false;
    for (let j = 0; j <= k; ++j) {
      const inFront = S.depth[j] !== null && S.depth[j] > 0;  // behind the camera: a break
      if (inFront && pen) ctx.lineTo(cam.cx + S.pixel[j][0], cam.cy + S.pixel[j][1]);
      else if (inFront) ctx.moveTo(cam.cx + S.pixel[j][0], cam.cy + S.pixel[j][1]);
      pen = inFront;
    }
    ctx.stroke();
    ctx.fillStyle = S.depth[k] > 0 ? '#ffdd57' : '#d62728';
    ctx.beginPath();
    ctx.arc(cam.cx + S.pixel[k][0], cam.cy + S.pixel[k][1], 7, 0, 2 * Math.PI);
    ctx.fill();
    ctx.fillStyle = '#c8d0d8';
    ctx.font = '16px system-ui, sans-serif';
    ctx.fillText(`camera image ${cam.cols} x ${cam.rows} px: target track, centre +`, 10, 22);
  }

  // ---- the step: scene, image, figures
  let step = 0;
  const fixed = (v, digits, unit) => (v === null ? '\u2014' : `${v.toFixed(digits)} ${unit}`);
  function showStep(k) {
    step = Math.min(n - 1, Math.max(0, k | 0));
    const p = v3(S.p[step]);
    const e = S.euler[step];
    vehicle.position.copy(p);
    vehicle.rotation.set(e[0], e[1], e[2], 'ZYX');  // R = Rz(yaw) Ry(pitch) Rx(roll)
    flown.geometry.setDrawRange(0, step + 1);
    sight.geometry.attributes.position.setXYZ(0, p.x, p.y, p.z);
    sight.geometry.attributes.position.needsUpdate = true;
    let planned = 0;
    if (nodes) {
      const attribute = planGeometry.attributes.position;
      for (const q of S.plan[step]) if (q) attribute.setXYZ(planned++, q[0], q[1], q[2]);
      attribute.needsUpdate = true;
    }
    planGeometry.setDrawRange(0, planned);
    plan.visible = planDots.visible = planned > 0;
    const c = spawnAt[step];
    cube.visible = c >= 0;
    cubeEllipsoids.forEach((m, i) => { m.visible = i === c; });
    if (c >= 0) {
      cube.position.copy(v3(S.cube[step]));
      cubeEllipsoids[c].position.copy(cube.position);
    }
    goals.forEach((g, i) => g.scale.setScalar(i === S.goal[step] ? 1.6 : 0.8));
    drawImage(step);
    $('f-step').textContent = `${step} of ${n - 1}`;
    $('f-time').textContent = fixed(S.t[step], 2, 's');
    $('f-phase').textContent = S.phase[step];
    $('f-pixel').textContent = fixed(S.pixel_error[step], 1, 'px');
    $('f-clearance').textContent = fixed(S.clearance[step], 3, 'm');
    $('f-compute').textContent = fixed(S.compute_us[step], 0, 'us');
    $('f-status').textContent = `${S.status[step]} (${S.source[step]})`;
    $('scrub').value = String(step);
    draw();
  }
  let size = '';
  function draw() {
    const w = view.clientWidth || 640, h = view.clientHeight || 480;
    if (size !== `${w}x${h}`) {  // resizing reallocates the drawing buffer: only when it changed
      size = `${w}x${h}`;
      renderer.setSize(w, h);
      camera.aspect = w / h;
      camera.updateProjectionMatrix();
    }
    placeCamera();
    renderer.render(scene, camera);
  }

  // ---- the timeline
  const scrub = $('scrub');
  scrub.max = String(n - 1);
  scrub.addEventListener('input', () => { stop(); showStep(Number(scrub.value)); });
  const dt = n > 1 ? S.t[1] - S.t[0] : 0.01;
  // Playing: a 20 ms timer (not requestAnimationFrame, which headless browsers run rarely)
  // shows the step that the time elapsed since Play reached.
  let playing = null;
  function stop() {
    if (playing) clearInterval(playing.timer);
    playing = null;
    $('play').textContent = 'Play';
  }
  function tick() {
    const k = playing.step + Math.floor((performance.now() - playing.since) / 1000 * Number($('speed').value) / dt);
    showStep(k);
    if (k >= n - 1) stop();
  }
  $('play').addEventListener('click', () => {
    if (playing) return stop();
    playing = { step: step >= n - 1 ? 0 : step, since: performance.now(), timer: setInterval(tick, 20) };
    $('play').textContent = 'Pause';
  });
  window.addEventListener('keydown', (e) => {  // space: play/pause; arrows: a step (shift: 10)
    if (e.target.tagName === 'INPUT' || e.target.tagName === 'SELECT') return;
    if (e.key === ' ') $('play').click();
    else if (e.key === 'ArrowLeft' || e.key === 'ArrowRight') {
      stop();
      showStep(step + (e.key === 'ArrowRight' ? 1 : -1) * (e.shiftKey ? 10 : 1));
    } else return;
    e.preventDefault();
  });
  const hashStep = () => { const m = /step=(\d+)/.exec(location.hash); return m ? Number(m[1]) : null; };
  window.addEventListener('hashchange', () => { if (hashStep() !== null) { stop(); showStep(hashStep()); } });
  window.addEventListener('resize', draw);

  $('scene').textContent = `${F.name}, seed ${F.seed}: ${F.summary}`;
  $('legend').innerHTML = [['box', '#8a939c'], ['safety ellipsoid', '#ff9f1c'], ['vehicle and path', '#1f5fbf'],
    ['planned horizon', '#2ca02c'], ['goal', '#9467bd'], ['moving cube', '#d62728'],
    ...(F.failure !== 'none' ? [[`failure: ${F.failure}`, '#d62728']] : [])]
    .map(([name, color]) => `<span class="swatch" style="background:${color}"></span>${name}`).join('');

  // ---- the test hook: what the scene holds, counted from the scene itself
  function summary() {
    const count = {};
    scene.traverse((o) => { if (o.userData.kind) count[o.userData.kind] = (count[o.userData.kind] || 0) + 1; });
    return { steps: n, step, boxes: count.box || 0, ellipsoids: count.ellipsoid || 0, vehicle: count.vehicle || 0,
             cube: count.cube || 0, cube_visible: cube.visible, cube_paths: count.cube_path || 0,
             goals: count.goal || 0, target: count.target || 0, failure: count.failure || 0,
             horizon_points: plan.visible ? planGeometry.drawRange.count : 0,
             webgl: renderer.capabilities.isWebGL2 ? 2 : 1, errors: window.sightlineErrors.length };
  }
  window.sightlineReplay = { summary, showStep, get step() { return step; } };

  showStep(hashStep() ?? 0);
  if (/\bplay\b/.test(location.hash)) $('play').click();  // #play: start playing (the test's too)
  $('test-summary').textContent = JSON.stringify(summary());
  if (!window.sightlineErrors.length) document.title = 'Sightline replay: ready';
})();
