// upright360's page: upload a panorama to /pipeline (multipart answer), show what came back.
// Frames follow docs/conventions.md: x at the image centre, y to the left, z up.
import * as THREE from "three";
import { EXRLoader } from "three/addons/loaders/EXRLoader.js";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const $ = (id) => document.getElementById(id);
const state = { urls: [], sphere: null, points: null, scene: null };

// ---- talking to the service ---------------------------------------------------------------

function pipelineUrl() {
  const params = new URLSearchParams({ output: "multipart", ply: "gravity", glb: "true" });
  params.set("threshold_deg", $("threshold").value || "14");
  params.set("refine", $("refine").checked ? "true" : "false");
  const up = $("upright").value.trim();
  if (up) params.set("upright", up);
  return `/pipeline?${params}`;
}

/** Parts of a multipart/mixed body: [{type, bytes}] in order. */
function parseMultipart(buffer, contentType) {
  const boundary = /boundary=([^;]+)/.exec(contentType)[1];
  const bytes = new Uint8Array(buffer);
  const marker = new TextEncoder().encode(`--${boundary}`);
  const starts = [];
  for (let i = 0; i <= bytes.length - marker.length; i++) {
    let match = true;
    for (let j = 0; j < marker.length && match; j++) match = bytes[i + j] === marker[j];
    if (match) { starts.push(i); i += marker.length - 1; }
  }
  const parts = [];
  for (let k = 0; k + 1 < starts.length; k++) {
    const begin = starts[k] + marker.length + 2; // after "--boundary\r\n"
    const end = starts[k + 1] - 2; // before "\r\n--boundary"
    const chunk = bytes.subarray(begin, end);
    let split = 0;
    while (split + 3 < chunk.length && !(chunk[split] === 13 && chunk[split + 1] === 10 &&
           chunk[split + 2] === 13 && chunk[split + 3] === 10)) split++;
    const headers = new TextDecoder().decode(chunk.subarray(0, split));
    const type = /content-type:\s*([^\r\n]+)/i.exec(headers)[1].trim();
    parts.push({ type, bytes: chunk.slice(split + 4) });
  }
  return parts;
}

async function level(file) {
  const body = new FormData();
  body.append("image", file, file.name);
  const headers = {};
  if ($("apikey").value) headers["X-API-Key"] = $("apikey").value;
  const response = await fetch(pipelineUrl(), { method: "POST", body, headers });
  if (!response.ok) {
    let error = { code: `http_${response.status}`, message: response.statusText };
    try { error = (await response.json()).error; } catch { /* not JSON */ }
    throw Object.assign(new Error(error.message), { code: error.code, status: response.status });
  }
  const parts = parseMultipart(await response.arrayBuffer(), response.headers.get("content-type"));
  const json = JSON.parse(new TextDecoder().decode(parts[0].bytes));
  return { json, aligned: parts[1], exr: parts[2], ply: parts[3], glb: parts[4] };
}

// ---- drawing ------------------------------------------------------------------------------

const VIRIDIS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];

function viridis(t) {
  const x = Math.min(Math.max(t, 0), 1) * (VIRIDIS.length - 1);
  const i = Math.min(Math.floor(x), VIRIDIS.length - 2);
  const f = x - i;
  return VIRIDIS[i].map((c, k) => Math.round(c + f * (VIRIDIS[i + 1][k] - c)));
}

function percentile(sorted, p) {
  return sorted[Math.min(sorted.length - 1, Math.floor(p * sorted.length))];
}

/** The depth EXR (float32, channel Y, 0 = invalid) as a colour map with its scale: metres when
 * the answer's depth_metric says so (from the floor, the camera camera_height_m above it, or
 * a metric model), relative distances otherwise (with the answer's scale_reason). */
function drawDepth(exrBytes, answer) {
  const metric = answer.depth_metric;
  const loader = new EXRLoader().setDataType(THREE.FloatType).setOutputFormat(THREE.RedFormat);
  const exr = loader.parse(exrBytes.buffer.slice(exrBytes.byteOffset, exrBytes.byteOffset + exrBytes.byteLength));
  const { width, height, data } = exr;
  const valid = Array.from(data).filter((d) => d > 0).sort((a, b) => a - b);
  const near = valid.length ? percentile(valid, 0.02) : 0;
  const far = valid.length ? percentile(valid, 0.98) : 1;
  const canvas = $("depth");
  canvas.width = width;
  canvas.height = height;
  const context = canvas.getContext("2d");
  const image = context.createImageData(width, height);
  for (let r = 0; r < height; r++) {
    for (let u = 0; u < width; u++) {
      const d = data[(height - 1 - r) * width + u]; // the loader's rows run bottom-up
      const [R, G, B] = d > 0 ? viridis((d - near) / Math.max(far - near, 1e-6)) : [0, 0, 0];
      const o = 4 * (r * width + u);
      image.data.set([R, G, B, 255], o);
    }
  }
  context.putImageData(image, 0, 0);
  const scale = $("depth-scale").getContext("2d");
  for (let x = 0; x < 256; x++) {
    const [R, G, B] = viridis(x / 255);
    scale.fillStyle = `rgb(${R},${G},${B})`;
    scale.fillRect(x, 0, 1, 12);
  }
  const unit = metric ? " m" : " (relative)";
  $("depth-near").textContent = `${near.toFixed(2)}${unit}`;
  $("depth-far").textContent = `${far.toFixed(2)}${unit}`;
  const how = answer.scale_source === "floor"
    ? `metres from the floor, the camera ${answer.camera_height_m.toFixed(2)} m above it`
    : "metres";
  $("depth-caption").textContent = metric
    ? `Depth along the ray (${how}; colour map viridis)`
    : `Depth along the ray (relative: ${answer.scale_reason || "the model's scale is not metres"}; colour map viridis)`;
}

/** The horizon on the input: for every longitude, the latitude where d . v = 0. A partial
 * photo sphere's input is a window of its full canvas (the answer's input.photo_sphere). */
function drawHorizon(v, partial) {
  const img = $("input-image");
  const canvas = $("horizon");
  canvas.width = img.naturalWidth;
  canvas.height = img.naturalHeight;
  const context = canvas.getContext("2d");
  const [w, h] = [canvas.width, canvas.height];
  const scale = partial ? w / partial.cropped_width : 1;
  const [fullW, fullH] = partial ? [2 * partial.full_height * scale, partial.full_height * scale] : [w, h];
  const [left, top] = partial ? [(partial.cropped_left || 0) * scale, (partial.cropped_top || 0) * scale] : [0, 0];
  context.clearRect(0, 0, w, h);
  context.strokeStyle = "#ff2d95";
  context.lineWidth = Math.max(2, w / 400);
  context.beginPath();
  for (let u = 0; u <= w; u += Math.max(1, w / 720)) {
    const lon = (2 * Math.PI * (((u + left) % fullW) + 0.5)) / fullW - Math.PI;
    const lat = Math.atan2(-(Math.cos(lon) * v[0] - Math.sin(lon) * v[1]), v[2]);
    const r = ((Math.PI / 2 - lat) * fullH) / Math.PI - 0.5 - top;
    if (u === 0) context.moveTo(u, r); else context.lineTo(u, r);
  }
  context.stroke();
}

function fact(name, value) {
  const dt = document.createElement("dt");
  dt.textContent = name;
  const dd = document.createElement("dd");
  dd.textContent = value;
  dd.dataset.field = name;
  $("facts").append(dt, dd);
}

/** Where the up vector came from, and the file's own pose beside an answer from the image. */
function vectorSource(json) {
  const pose = json.metadata_pose;
  const said = pose ? `pitch ${pose.pitch_deg.toFixed(2)}°, roll ${pose.roll_deg.toFixed(2)}°` : "";
  if (json.source === "request") return "the request's upright";
  if (json.source === "metadata") return `the file's Photo Sphere pose (${said})`;
  if (!pose) return "the image (the file gives no pose)";
  const apart = `${json.metadata_angle_deg.toFixed(2)}° from the file's pose (${said})`;
  return `the image, ${json.metadata_disagrees ? "disagreeing: " : ""}${apart}`;
}

/** The GPano properties written as attributes in an image's XMP (numbers where they are). */
function photoSphere(bytes) {
  const text = new TextDecoder("latin1").decode(bytes.subarray(0, Math.min(bytes.length, 1 << 17)));
  const found = {};
  for (const [, name, value] of text.matchAll(/GPano:(\w+)="([^"]*)"/g)) {
    found[name] = value !== "" && !Number.isNaN(Number(value)) ? Number(value) : value;
  }
  return found;
}

/** The viewer's first view (degrees) from an image's written Photo Sphere XMP: its initial
 * view's heading relative to the image centre's (the centre when absent), and its pitch. The
 * viewer's longitude 180 looks at the image centre. */
function initialView(gpano) {
  const heading = gpano.InitialViewHeadingDegrees ?? gpano.PoseHeadingDegrees ?? 0;
  const lon = 180 + heading - (gpano.PoseHeadingDegrees ?? 0);
  return { lon: ((lon % 360) + 360) % 360, lat: gpano.InitialViewPitchDegrees ?? 0 };
}

function showFacts(json) {
  $("facts").replaceChildren();
  const f = (x, digits = 2) => (x === null || x === undefined ? "none" : Number(x).toFixed(digits));
  fact("up vector", json.upright.map((x) => x.toFixed(4)).join(", "));
  fact("tilt", `${f(json.tilt_deg)}°`);
  fact("pitch", `${f(json.pitch_deg)}°`);
  fact("roll", `${f(json.roll_deg)}°`);
  fact("confidence", f(json.confidence, 3));
  fact("flipped suspect", json.flipped_suspect ? "yes" : "no");
  fact("refined by lines", json.refined ? `yes (${json.inliers} segments)` : "no");
  fact("how", json.refine_reason || "not refined");
  fact("vector from", vectorSource(json));
  fact("orientation prior", json.orientation || "none (no axis decision)");
  if (json.abstained) fact("abstained", json.abstain_reason);
  fact("rotated", json.applied ? "yes" : `no: ${json.applied_reason}`);
  fact("depth scale", json.scale_source === "floor"
    ? `metres from the floor (${(100 * json.floor_inlier_share).toFixed(0)}% of the view below on it)` +
      (json.room_height_m ? `; room ${json.room_height_m.toFixed(2)} m high` : "")
    : json.scale_source === "model" ? "metres (the model's)" : `relative: ${json.scale_reason}`);
  fact("timings", Object.entries(json.timings_ms).map(([k, t]) => `${k} ${t.toFixed(0)} ms`).join(", "));
}

// ---- 3D views -----------------------------------------------------------------------------

function renderer(canvas) {
  const r = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  r.setPixelRatio(window.devicePixelRatio);
  const resize = () => {
    const w = canvas.clientWidth || 640;
    r.setSize(w, Math.round(w / 2), false);
  };
  resize();
  return r;
}

/** A sphere seen from inside, textured with a panorama; drag or arrow keys turn the view. */
function sphereView(canvas) {
  const scene = new THREE.Scene();
  const camera = new THREE.PerspectiveCamera(75, 2, 0.1, 100);
  const geometry = new THREE.SphereGeometry(10, 96, 48);
  geometry.scale(-1, 1, 1); // seen from inside, longitude increasing to the right
  const material = new THREE.MeshBasicMaterial();
  scene.add(new THREE.Mesh(geometry, material));
  const gl = renderer(canvas);
  const view = { lon: 0, lat: 0 };
  const draw = () => {
    const phi = THREE.MathUtils.degToRad(90 - view.lat);
    const theta = THREE.MathUtils.degToRad(view.lon);
    camera.lookAt(Math.sin(phi) * Math.cos(theta), Math.cos(phi), Math.sin(phi) * Math.sin(theta));
    gl.render(scene, camera);
  };
  let drag = null;
  canvas.addEventListener("pointerdown", (e) => { drag = { x: e.clientX, y: e.clientY, ...view }; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    view.lon = drag.lon - (e.clientX - drag.x) * 0.2;
    view.lat = Math.max(-85, Math.min(85, drag.lat + (e.clientY - drag.y) * 0.2));
    draw();
  });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("keydown", (e) => {
    const step = { ArrowLeft: [-5, 0], ArrowRight: [5, 0], ArrowUp: [0, 5], ArrowDown: [0, -5] }[e.key];
    if (!step) return;
    e.preventDefault();
    view.lon += step[0];
    view.lat = Math.max(-85, Math.min(85, view.lat + step[1]));
    draw();
  });
  return {
    show(url, start = { lon: 180, lat: 0 }) {
      Object.assign(view, start);
      canvas.dataset.view = JSON.stringify(view);
      new THREE.TextureLoader().load(url, (texture) => {
        texture.colorSpace = THREE.SRGBColorSpace;
        material.map = texture;
        material.needsUpdate = true;
        draw();
      });
    },
    draw,
  };
}

/** Points of the PLY (float32 x, y, z metres, uint8 r, g, b), in the gravity frame. */
function pointView(canvas) {
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x101418);
  const camera = new THREE.PerspectiveCamera(60, 2, 0.05, 200);
  camera.position.set(0, 6, 8);
  const gl = renderer(canvas);
  const controls = new OrbitControls(camera, canvas);
  controls.addEventListener("change", () => gl.render(scene, camera));
  let cloud = null;
  return {
    show(plyBytes) {
      const text = new TextDecoder().decode(plyBytes.subarray(0, 400));
      const count = Number(/element vertex (\d+)/.exec(text)[1]);
      const start = text.indexOf("end_header\n") + "end_header\n".length;
      const view = new DataView(plyBytes.buffer, plyBytes.byteOffset + start);
      const positions = new Float32Array(3 * count);
      const colours = new Float32Array(3 * count);
      for (let i = 0; i < count; i++) {
        const o = 15 * i;
        const [x, y, z] = [0, 4, 8].map((k) => view.getFloat32(o + k, true));
        positions.set([-y, z, -x], 3 * i); // ours (x ahead, y left, z up) in three.js' axes
        colours.set([view.getUint8(o + 12) / 255, view.getUint8(o + 13) / 255, view.getUint8(o + 14) / 255], 3 * i);
      }
      const geometry = new THREE.BufferGeometry();
      geometry.setAttribute("position", new THREE.BufferAttribute(positions, 3));
      geometry.setAttribute("color", new THREE.BufferAttribute(colours, 3));
      if (cloud) scene.remove(cloud);
      cloud = new THREE.Points(geometry, new THREE.PointsMaterial({ size: 0.03, vertexColors: true }));
      scene.add(cloud);
      gl.render(scene, camera);
    },
    draw: () => gl.render(scene, camera),
  };
}

/** The glTF scene of the answer (a textured mesh, glTF's +Y up, the camera at the origin),
 * loaded with three.js' GLTFLoader and seen from just behind the camera's place. */
function sceneView(canvas) {
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x101418);
  const camera = new THREE.PerspectiveCamera(75, 2, 0.02, 200);
  camera.position.set(0, 0.3, -0.6);
  const gl = renderer(canvas);
  const controls = new OrbitControls(camera, canvas);
  controls.target.set(0, 0, 0.5);
  controls.update();
  controls.addEventListener("change", () => gl.render(scene, camera));
  let model = null;
  return {
    show(glbBytes) {
      const buffer = glbBytes.buffer.slice(glbBytes.byteOffset, glbBytes.byteOffset + glbBytes.byteLength);
      new GLTFLoader().parse(buffer, "", (gltf) => {
        if (model) scene.remove(model);
        model = gltf.scene;
        scene.add(model);
        gl.render(scene, camera);
        document.body.dataset.sceneLoaded = "true";
      }, (error) => { throw error; });
    },
    draw: () => gl.render(scene, camera),
  };
}

// ---- the page -----------------------------------------------------------------------------

function blobUrl(part) {
  const url = URL.createObjectURL(new Blob([part.bytes], { type: part.type }));
  state.urls.push(url);
  return url;
}

function selectTab(which) {
  for (const name of ["sphere", "points", "scene"]) {
    const on = name === which;
    $(`tab-${name}`).setAttribute("aria-selected", String(on));
    $(`view-${name}`).hidden = !on;
  }
  state[which].draw();
}

async function submit(file) {
  $("error").hidden = true;
  $("status").textContent = `Levelling ${file.name}…`;
  $("go").disabled = true;
  document.body.setAttribute("aria-busy", "true");
  try {
    const { json, aligned, exr, ply, glb } = await level(file);
    for (const url of state.urls.splice(0)) URL.revokeObjectURL(url);
    const original = URL.createObjectURL(file);
    state.urls.push(original);
    const alignedUrl = blobUrl(aligned);
    $("results").hidden = false;
    const partial = json.input.partial ? json.input.photo_sphere : null;
    $("input-image").onload = () => drawHorizon(json.upright, partial);
    $("input-image").src = original;
    $("aligned-image").src = alignedUrl;
    drawDepth(exr.bytes, json);
    showFacts(json);
    const start = initialView(photoSphere(aligned.bytes));
    const show = () => state.sphere.show($("show-original").checked ? original : alignedUrl, start);
    show();
    $("show-original").onchange = show;
    state.points.show(ply.bytes);
    state.scene.show(glb.bytes);
    $("download-aligned").href = alignedUrl;
    $("download-depth").href = blobUrl(exr);
    $("download-ply").href = blobUrl(ply);
    $("download-glb").href = blobUrl(glb);
    $("status").textContent = `Done: tilt ${json.tilt_deg.toFixed(2)}°.`;
    document.body.dataset.result = JSON.stringify(json);
  } catch (error) {
    $("status").textContent = "";
    $("error").textContent = `${error.code || "error"}: ${error.message}`;
    $("error").hidden = false;
  } finally {
    $("go").disabled = false;
    document.body.removeAttribute("aria-busy");
  }
}

state.sphere = sphereView($("sphere"));
state.points = pointView($("points"));
state.scene = sceneView($("scene"));
$("tab-sphere").addEventListener("click", () => selectTab("sphere"));
$("tab-points").addEventListener("click", () => selectTab("points"));
$("tab-scene").addEventListener("click", () => selectTab("scene"));
$("upload").addEventListener("submit", (e) => {
  e.preventDefault();
  const file = $("file").files[0];
  if (file) submit(file);
});
const drop = $("drop");
drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
drop.addEventListener("dragleave", () => drop.classList.remove("over"));
drop.addEventListener("drop", (e) => {
  e.preventDefault();
  drop.classList.remove("over");
  const file = e.dataTransfer.files[0];
  if (file) { $("file").files = e.dataTransfer.files; submit(file); }
});
$("file").addEventListener("change", () => { if ($("file").files[0]) submit($("file").files[0]); });
document.body.dataset.ready = "true";
