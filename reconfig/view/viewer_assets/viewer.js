// reconfig viewer: plays the frames that reconfig/viewer.py embeds as JSON, with three.js.
// Orbit with the mouse, scrub with the slider. Exposes window.reconfigViewer for tests.
(function () {
  "use strict";
  const data = JSON.parse(document.getElementById("reconfig-data").textContent);
  const FACE_NORMALS = [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]];
  const FACE_NAMES = ["+x", "+y", "-x", "-y", "+z", "-z"];
  const MODULE_HALF = 0.46, PLATE = [0.32, 0.05], ARM_RADIUS = 0.09;

  const view = document.getElementById("view");
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  view.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x0b0e18);
  scene.add(new THREE.AmbientLight(0xffffff, 0.9));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(4, 6, 10);
  scene.add(sun);

  // lattice z is up, as in MuJoCo
  const camera = new THREE.PerspectiveCamera(40, 1, 0.05, 500);
  camera.up.set(0, 0, 1);
  const lo = new THREE.Vector3(...data.extent[0]), hi = new THREE.Vector3(...data.extent[1]);
  const centre = lo.clone().add(hi).multiplyScalar(0.5);
  const radius = Math.max(hi.clone().sub(lo).length() / 2, 1);
  const dist = radius / Math.sin((40 * Math.PI) / 360);
  camera.position.copy(centre).add(new THREE.Vector3(0.62, -0.55, 0.47).normalize().multiplyScalar(dist));
  const controls = new THREE.OrbitControls(camera, renderer.domElement);
  controls.target.copy(centre);
  controls.update();

  function plateGeometry(face) {
    const size = [2 * PLATE[0], 2 * PLATE[0], 2 * PLATE[0]];
    const axis = FACE_NORMALS[face].findIndex((v) => v !== 0);
    size[axis] = 2 * PLATE[1];
    const g = new THREE.BoxGeometry(...size);
    const n = FACE_NORMALS[face];
    const off = MODULE_HALF + PLATE[1] / 2;
    g.translate(n[0] * off, n[1] * off, n[2] * off);
    return g;
  }

  function cube(typeIndex, half, opacity, kind) {
    const t = data.types[typeIndex];
    const group = new THREE.Group();
    const transparent = opacity < 1;
    const body = new THREE.Mesh(
      new THREE.BoxGeometry(2 * half, 2 * half, 2 * half),
      new THREE.MeshStandardMaterial({ color: t.colour, roughness: 0.6, metalness: 0.1, transparent, opacity,
                                       depthWrite: !transparent }));
    body.userData.kind = kind;
    group.add(body);
    if (!transparent) {
      const edges = new THREE.LineSegments(new THREE.EdgesGeometry(body.geometry),
                                           new THREE.LineBasicMaterial({ color: 0x000000 }));
      group.add(edges);
    }
    return group;
  }

  function facePlate(group, face, opacity) {
    const plate = new THREE.Mesh(plateGeometry(face), new THREE.MeshStandardMaterial({
      color: 0x101014, roughness: 0.3, transparent: opacity < 1, opacity }));
    plate.userData.kind = "face";
    group.add(plate);
  }

  const modules = data.modules.map((ti) => {
    const g = cube(ti, MODULE_HALF, 1, "module");
    const face = data.types[ti].face;
    if (face !== null) facePlate(g, face, 1);
    scene.add(g);
    return g;
  });

  const ghosts = data.goal.map((e) => {
    const g = cube(e.type, 0.5, 0.22, "ghost");
    if (e.facing !== null) {
      // the goal gives a world direction: the plate sits on that side of the ghost cell
      facePlate(g, e.facing, 0.4);
    }
    g.position.set(...e.pos);
    scene.add(g);
    return g;
  });

  const armMaterial = new THREE.MeshStandardMaterial({ color: 0xd0d6e0, metalness: 0.4, roughness: 0.4 });
  const endMaterial = new THREE.MeshStandardMaterial({ color: 0xf08c1a });
  const jointMaterial = new THREE.MeshStandardMaterial({ color: 0x595e6b });
  const arm = new THREE.Group();
  const armLinks = [], armJoints = [];
  const nArm = data.arm_points;
  for (let n = 0; n + 1 < nArm; n++) {
    const link = new THREE.Mesh(new THREE.CylinderGeometry(ARM_RADIUS, ARM_RADIUS, 1, 16), armMaterial);
    link.userData.kind = "arm";
    arm.add(link);
    armLinks.push(link);
  }
  for (let n = 0; n < nArm; n++) {
    const end = n === 0 || n === nArm - 1;
    const joint = new THREE.Mesh(new THREE.SphereGeometry(ARM_RADIUS * (end ? 1.9 : 1.5), 16, 12),
                                 end ? endMaterial : jointMaterial);
    joint.userData.kind = "arm";
    arm.add(joint);
    armJoints.push(joint);
  }
  scene.add(arm);

  const legend = document.getElementById("legend");
  data.types.forEach((t) => {
    const row = document.createElement("div");
    const sw = document.createElement("span");
    sw.style.background = t.colour;
    row.appendChild(sw);
    row.appendChild(document.createTextNode(t.face === null ? t.name : `${t.name} [${FACE_NAMES[t.face]}]`));
    legend.appendChild(row);
  });

  const yAxis = new THREE.Vector3(0, 1, 0);
  function placeLink(mesh, a, b) {
    const d = b.clone().sub(a);
    mesh.position.copy(a).add(b).multiplyScalar(0.5);
    mesh.scale.set(1, Math.max(d.length(), 1e-6), 1);
    mesh.quaternion.setFromUnitVectors(yAxis, d.normalize());
  }

  const scrub = document.getElementById("scrub");
  const caption = document.getElementById("caption");
  const count = document.getElementById("count");
  const showGhosts = document.getElementById("ghosts");
  scrub.max = String(data.frames.length - 1);
  let current = 0;

  function setFrame(k) {
    current = Math.max(0, Math.min(data.frames.length - 1, k | 0));
    const f = data.frames[current];
    modules.forEach((g, m) => {
      g.position.set(f.p[3 * m], f.p[3 * m + 1], f.p[3 * m + 2]);
      g.quaternion.set(f.q[4 * m], f.q[4 * m + 1], f.q[4 * m + 2], f.q[4 * m + 3]);
    });
    const sat = data.satisfied[f.s];
    ghosts.forEach((g, n) => { g.visible = showGhosts.checked && !sat[n]; });
    arm.visible = f.a !== null;
    if (f.a !== null) {
      const pts = [];
      for (let n = 0; n < nArm; n++) pts.push(new THREE.Vector3(f.a[3 * n], f.a[3 * n + 1], f.a[3 * n + 2]));
      armLinks.forEach((link, n) => placeLink(link, pts[n], pts[n + 1]));
      armJoints.forEach((j, n) => j.position.copy(pts[n]));
    }
    caption.textContent = f.c;
    count.textContent = `${current + 1}/${data.frames.length}`;
    scrub.value = String(current);
  }

  let playing = false, speed = 1, last = null, acc = 0;
  const playButton = document.getElementById("play");
  function setPlaying(on) {
    playing = on;
    playButton.textContent = on ? "pause" : "play";
    last = null;
  }
  playButton.addEventListener("click", () => {
    if (!playing && current === data.frames.length - 1) setFrame(0);
    setPlaying(!playing);
  });
  function stepMove(dir) {
    const starts = data.moves;
    let target = dir > 0 ? starts.find((s) => s > current) : [...starts].reverse().find((s) => s < current);
    if (target === undefined) target = dir > 0 ? data.frames.length - 1 : 0;
    setPlaying(false);
    setFrame(target);
  }
  document.getElementById("prev").addEventListener("click", () => stepMove(-1));
  document.getElementById("next").addEventListener("click", () => stepMove(1));
  document.getElementById("speed").addEventListener("change", (e) => { speed = Number(e.target.value); });
  scrub.addEventListener("input", () => { setPlaying(false); setFrame(Number(scrub.value)); });
  showGhosts.addEventListener("change", () => setFrame(current));
  window.addEventListener("keydown", (e) => {
    if (e.key === " ") { e.preventDefault(); playButton.click(); }
    else if (e.key === "ArrowRight") { setPlaying(false); setFrame(current + 1); }
    else if (e.key === "ArrowLeft") { setPlaying(false); setFrame(current - 1); }
    else if (e.key === "PageDown") stepMove(1);
    else if (e.key === "PageUp") stepMove(-1);
  });

  function resize() {
    const w = view.clientWidth, h = view.clientHeight;
    renderer.setSize(w, h);
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
  }
  window.addEventListener("resize", resize);

  function animate(time) {
    if (playing) {
      if (last !== null) acc += ((time - last) / 1000) * data.fps * speed;
      last = time;
      if (acc >= 1) {
        const next = current + Math.floor(acc);
        acc -= Math.floor(acc);
        setFrame(next);
        if (current === data.frames.length - 1) setPlaying(false);
      }
    }
    controls.update();
    renderer.render(scene, camera);
    requestAnimationFrame(animate);
  }

  function countMeshes(kind) {
    let n = 0;
    scene.traverse((o) => { if (o.isMesh && o.userData.kind === kind) n++; });
    return n;
  }

  resize();
  // viewer.html#frame=K opens at frame K
  const start = /frame=(\d+)/.exec(window.location.hash);
  setFrame(start ? Number(start[1]) : 0);
  requestAnimationFrame(animate);
  window.reconfigViewer = { setFrame, countMeshes, frames: data.frames.length, ready: true,
                            frame: () => current, renderedFrames: () => renderer.info.render.frame };
})();
