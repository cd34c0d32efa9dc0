// Face beautification page: upload, per-part sliders (for every face, or for one face picked in
// the list or on the photo), before/after, download; or the camera, beautified live over a
// WebSocket, with snapshots. No build step.
"use strict";

const PARTS = [
  ["jawline", "Jawline"],
  ["right_brow", "Right brow"],
  ["left_brow", "Left brow"],
  ["nose_bridge", "Nose bridge"],
  ["nostrils", "Nostrils"],
  ["right_eye", "Right eye"],
  ["left_eye", "Left eye"],
  ["outer_lip", "Outer lip"],
  ["inner_lip", "Inner lip"],
];
const EXTENSIONS = { JPEG: "jpg", PNG: "png", WEBP: "webp" };
const DEBOUNCE_MS = 60;
const WAIT_NOTICE_MS = 500; // a render slower than this says that it is waiting
const UPLOAD_NOTICE_MS = 3000; // likewise an upload, which takes a second or more anyway
const CAMERA_WIDTH = 640; // frames are sent at most this size (the server allows 1280 x 720)
const CAMERA_HEIGHT = 480;
const CAMERA_QUALITY = 0.8; // JPEG quality of the frames sent
// Frames sent and not yet answered, at most: one being beautified and one waiting, so that the
// server starts the next frame as soon as it has sent a result (it keeps only the newest
// frame waiting, and says how many it dropped).
const CAMERA_IN_FLIGHT = 2;
// Without word of a new camera frame by then (browsers may not report the frames of a video
// that is not shown), the frame the camera shows is sent anyway.
const CAMERA_FRAME_WAIT_MS = 100;
const SNAPSHOT_NAME = "shapemetric-snapshot.jpg";
const ALL_FACES = -1; // state.selected when the sliders apply to every face

const $ = (id) => document.getElementById(id);
const state = {
  id: null, // session id from POST /api/sessions
  format: "PNG",
  resultUrl: null, // object URL of the displayed result
  timer: null,
  busy: false, // a render request is in flight
  pending: null, // "preview" or "full": what to render next (sliders moved meanwhile)
  waiting: 0, // requests showing the waiting bar
  showOriginal: false,
  resultFull: false, // the displayed result is at full resolution (not a preview)
  width: 0, // the photo's size, pixels
  height: 0,
  faces: [], // each face's box [x0, y0, x1, y1], pixels of the photo, in the server's order
  faceWeights: [], // each face's part weights
  selected: ALL_FACES, // the face the sliders set, or ALL_FACES
};
const camera = {
  on: false,
  stream: null,
  socket: null,
  canvas: document.createElement("canvas"),
  url: null, // object URL of the displayed frame
  blob: null, // the displayed frame (a JPEG from the server), for a snapshot
  info: null, // the server's message about the frame that comes next
  sent: 0, // frames sent on this connection
  answered: 0, // frames answered
  dropped: 0, // frames the server dropped for a newer one (its count)
  encoding: false, // a frame is being encoded
  wantFrame: false, // room for a frame before the camera had a new one: send it at once
  frameTimer: null,
  sentTime: -1, // media time of the camera frame last sent
  latestTime: 0, // media time of the newest camera frame
  shown: [], // times (ms) at which the last frames were shown, for the frame rate
  faces: 0,
  statusTimer: null,
};

function setStatus(message, isError = false) {
  const status = $("status");
  status.textContent = message;
  status.classList.toggle("error", isError);
}

// After `delay` ms without an answer, show `message` and the waiting bar; call the returned
// function when the answer has come.
function waitNotice(delay, message) {
  let shown = false;
  const timer = setTimeout(() => {
    shown = true;
    state.waiting += 1;
    $("waiting").hidden = false;
    $("result").dataset.state = "waiting";
    setStatus(message);
  }, delay);
  return () => {
    clearTimeout(timer);
    if (!shown) return;
    state.waiting -= 1;
    if (state.waiting === 0) {
      $("waiting").hidden = true;
      delete $("result").dataset.state;
    }
  };
}

async function errorMessage(response) {
  try {
    const body = await response.json();
    if (body && typeof body.error === "string") return body.error;
  } catch (_) {
    // not JSON: fall through to the status line
  }
  return `the server answered ${response.status} ${response.statusText}`.trim();
}

function buildSliders() {
  const container = $("part-sliders");
  for (const [name, label] of PARTS) {
    const row = document.createElement("div");
    row.className = "slider";
    const id = `weight-${name}`;
    row.innerHTML =
      `<label for="${id}">${label}</label>` +
      `<input type="range" id="${id}" data-part="${name}" min="0" max="1" step="0.05" value="1">` +
      `<output for="${id}" id="${id}-value">1.00</output>`;
    container.append(row);
  }
}

function partInputs() {
  return Array.from(document.querySelectorAll("#part-sliders input[type=range]"));
}

function showValue(input, mixed = false) {
  $(`${input.id}-value`).textContent = mixed ? "mixed" : Number(input.value).toFixed(2);
}

// The sliders' weights (what the camera is sent).
function currentWeights() {
  const weights = {};
  for (const input of partInputs()) weights[input.dataset.part] = Number(input.value);
  return weights;
}

function defaultWeights() {
  return Object.fromEntries(PARTS.map(([name]) => [name, 1]));
}

// ---- faces: each has its own weights; the sliders set the one picked, or every face ----

// Indices of the faces the sliders set now.
function targetFaces() {
  if (state.selected === ALL_FACES) return state.faceWeights.map((_, i) => i);
  return [state.selected];
}

function setPart(part, value) {
  for (const i of targetFaces()) state.faceWeights[i][part] = value;
}

// The weights a render asks for: one object when every face has the same (the form every
// client knows), else {"faces": [{"weights": ...}, ...]}, one entry per face in order.
function requestWeights() {
  const all = state.faceWeights;
  if (all.length === 0) return currentWeights();
  const first = JSON.stringify(all[0]);
  if (all.every((w) => JSON.stringify(w) === first)) return { ...all[0] };
  return { faces: all.map((w) => ({ weights: { ...w } })) };
}

// The sliders show the picked face's weights; for every face, a part on which the faces differ
// shows their mean and "mixed".
function showFaceWeights() {
  const faces = targetFaces().map((i) => state.faceWeights[i]);
  if (faces.length === 0) return;
  const common = [];
  for (const input of partInputs()) {
    const values = faces.map((w) => w[input.dataset.part]);
    const mixed = values.some((v) => v !== values[0]);
    input.value = String(values.reduce((a, b) => a + b, 0) / values.length);
    showValue(input, mixed);
    common.push(mixed ? null : values[0]);
  }
  const all = $("weight-all");
  const same = common.every((v) => v !== null && v === common[0]);
  const inputs = partInputs();
  all.value = same
    ? String(common[0])
    : String(inputs.reduce((sum, input) => sum + Number(input.value), 0) / inputs.length);
  showValue(all, !same);
}

// The face list and the boxes on the photo, for the faces of a new session.
function buildFaces(faces) {
  state.faces = faces.map((face) => face.box);
  state.faceWeights = faces.map(() => currentWeights());
  const select = $("face");
  select.length = 1; // "All faces" stays
  const boxes = $("face-boxes");
  boxes.replaceChildren();
  faces.forEach((_, i) => {
    select.add(new Option(`Face ${i + 1}`, String(i)));
    const button = document.createElement("button");
    button.type = "button";
    button.className = "face-box";
    button.dataset.face = String(i);
    button.title = `Face ${i + 1}: click to set its sliders alone (again: all faces)`;
    button.setAttribute("aria-label", `Face ${i + 1}`);
    button.innerHTML = `<span aria-hidden="true">${i + 1}</span>`;
    button.addEventListener("click", () => selectFace(state.selected === i ? ALL_FACES : i));
    boxes.append(button);
  });
  $("face-picker").hidden = faces.length < 2;
  selectFace(ALL_FACES);
}

function selectFace(index) {
  state.selected = index;
  $("face").value = index === ALL_FACES ? "all" : String(index);
  for (const button of $("face-boxes").children) {
    button.setAttribute("aria-pressed", String(Number(button.dataset.face) === index));
  }
  $("reset").textContent = index === ALL_FACES ? "Reset" : `Reset face ${index + 1}`;
  showFaceWeights();
  layoutFaces();
}

// Place the face boxes over the photo shown (it keeps its aspect ratio inside its element).
function layoutFaces() {
  const boxes = $("face-boxes");
  const img = [$("result"), $("original")].find((element) => !element.hidden);
  const show = !camera.on && state.faces.length > 1 && img !== undefined && state.width > 0;
  boxes.hidden = !show;
  if (!show) return;
  const stage = $("stage").getBoundingClientRect();
  const rect = img.getBoundingClientRect();
  const scale = Math.min(rect.width / state.width, rect.height / state.height);
  const left = rect.left - stage.left + (rect.width - state.width * scale) / 2;
  const top = rect.top - stage.top + (rect.height - state.height * scale) / 2;
  const clamp = (v, hi) => Math.min(Math.max(v, 0), hi);
  state.faces.forEach(([x0, y0, x1, y1], i) => {
    const [a, b] = [clamp(x0, state.width), clamp(x1, state.width)];
    const [c, d] = [clamp(y0, state.height), clamp(y1, state.height)];
    Object.assign(boxes.children[i].style, {
      left: `${left + a * scale}px`,
      top: `${top + c * scale}px`,
      width: `${(b - a) * scale}px`,
      height: `${(d - c) * scale}px`,
    });
  });
}

function clearFaces() {
  state.faces = [];
  state.faceWeights = [];
  state.selected = ALL_FACES;
  $("face").length = 1;
  $("face").value = "all";
  $("face-picker").hidden = true;
  $("face-boxes").replaceChildren();
  $("reset").textContent = "Reset";
}

// While a slider moves: a preview (the photo at a browser's size, several times cheaper).
function schedule() {
  if (camera.on) {
    sendWeights();
    return;
  }
  clearTimeout(state.timer);
  state.timer = setTimeout(() => requestRender("preview"), DEBOUNCE_MS);
}

// When it is let go: the full-resolution photo (the one the download link gives).
function settle() {
  if (camera.on) return;
  clearTimeout(state.timer);
  requestRender("full");
}

// One request at a time; slider moves during a request are coalesced into one more request,
// at full resolution if any of them asked for it.
async function requestRender(kind) {
  state.pending = state.pending === "full" || kind === "full" ? "full" : "preview";
  if (state.busy) return;
  state.busy = true;
  try {
    while (state.pending !== null) {
      const next = state.pending;
      state.pending = null;
      await renderOnce(next);
    }
  } finally {
    state.busy = false;
  }
}

async function renderOnce(kind) {
  const id = state.id;
  if (id === null) return;
  const weights = requestWeights();
  const query = encodeURIComponent(JSON.stringify(weights));
  const preview = kind === "preview" ? "&preview=1" : "";
  const started = performance.now();
  const done = waitNotice(WAIT_NOTICE_MS, "Waiting for the server…");
  try {
    const response = await fetch(
      `/api/sessions/${encodeURIComponent(id)}/image?weights=${query}${preview}`,
    );
    if (!response.ok) throw new Error(await errorMessage(response));
    if (response.status === 204) return; // superseded by a newer request, answered instead
    const blob = await response.blob();
    if (id !== state.id) return; // a new photo was uploaded meanwhile
    await showResult(blob, weights, kind === "full");
    const what = kind === "full" ? "Updated" : "Preview";
    setStatus(`${what} in ${Math.round(performance.now() - started)} ms.`);
  } catch (err) {
    setStatus(err.message, true);
  } finally {
    done();
  }
}

function showResult(blob, weights, full) {
  const url = URL.createObjectURL(blob);
  const img = $("result");
  return new Promise((resolve) => {
    img.onload = () => {
      if (state.resultUrl) URL.revokeObjectURL(state.resultUrl);
      state.resultUrl = url;
      state.resultFull = full;
      img.dataset.weights = JSON.stringify(weights);
      img.dataset.size = full ? "full" : "preview";
      const link = $("download");
      if (full) {
        link.href = url;
        link.download = `beautified.${EXTENSIONS[state.format] || "png"}`;
      }
      // a preview is not what the download gives: the link waits for the full render
      link.setAttribute("aria-disabled", String(!full));
      updateView();
      resolve();
    };
    img.onerror = () => {
      URL.revokeObjectURL(url);
      setStatus("the result could not be displayed", true);
      resolve();
    };
    img.src = url;
  });
}

function updateView() {
  const hasResult = state.resultUrl !== null && !camera.on;
  $("result").hidden = !hasResult || state.showOriginal;
  $("original").hidden = !hasResult || !state.showOriginal;
  const hasFrame = camera.on && camera.url !== null;
  $("camera-result").hidden = !hasFrame || state.showOriginal;
  $("camera-video").hidden = !camera.on || !state.showOriginal;
  const toggle = $("toggle");
  toggle.setAttribute("aria-pressed", String(state.showOriginal));
  toggle.textContent = state.showOriginal ? "Show after" : "Show before";
  $("snapshot").disabled = !hasFrame;
  layoutFaces();
}

// Forget the shown photo and its result, so that nothing of it can be seen or downloaded once
// another photo is on its way (or has failed).
function clearResult() {
  if (state.resultUrl) URL.revokeObjectURL(state.resultUrl);
  state.resultUrl = null;
  state.resultFull = false;
  state.showOriginal = false;
  const link = $("download");
  link.removeAttribute("href");
  link.removeAttribute("download");
  link.setAttribute("aria-disabled", "true");
  for (const id of ["result", "original"]) {
    $(id).removeAttribute("src");
    delete $(id).dataset.weights;
    delete $(id).dataset.size;
  }
  clearFaces();
  updateView();
}

// Every slider back to 1 (the default: each part beautified fully), for the face picked (or
// every face), and the photo rendered so (or the camera sent them).
function resetWeights() {
  for (const i of targetFaces()) state.faceWeights[i] = defaultWeights();
  for (const input of [$("weight-all"), ...partInputs()]) {
    input.value = "1";
    showValue(input);
  }
  if (camera.on) sendWeights();
  else if (state.id) settle();
}

async function upload(file) {
  if (camera.on) stopCamera();
  state.id = null;
  clearResult();
  $("weights").disabled = true;
  $("toggle").disabled = true;
  $("reset").disabled = true;
  setStatus("Finding the faces and beautifying them…");
  const form = new FormData();
  form.append("photo", file);
  let info;
  const done = waitNotice(
    UPLOAD_NOTICE_MS,
    "Still finding the faces: the server may be busy with other people's photos…",
  );
  try {
    const response = await fetch("/api/sessions", { method: "POST", body: form });
    // 503: the server holds as many photos as it can; its message says when to try again
    if (!response.ok) throw new Error(await errorMessage(response));
    info = await response.json();
  } catch (err) {
    setStatus(err.message, true);
    return;
  } finally {
    done();
  }
  state.id = info.id;
  state.format = info.format;
  state.width = info.width;
  state.height = info.height;
  buildFaces(info.faces);
  for (const id of ["result", "original"]) {
    // the photo's own size, so that a preview is shown as large as the full render
    $(id).width = info.width;
    $(id).height = info.height;
  }
  $("original").src = `/api/sessions/${encodeURIComponent(info.id)}/original`;
  $("weights").disabled = false;
  $("toggle").disabled = false;
  $("reset").disabled = false;
  await requestRender("full");
  const faces = info.faces.length === 1 ? "1 face" : `${info.faces.length} faces`;
  const several = info.faces.length > 1 ? " Pick a face to set its sliders alone." : "";
  if (!$("status").classList.contains("error")) {
    setStatus(`${faces} found in a ${info.width} × ${info.height} photo.${several}`);
  }
}

// ---- camera mode: frames from getUserMedia, beautified by the server over a WebSocket ----

function sendWeights() {
  const socket = camera.socket;
  if (socket && socket.readyState === WebSocket.OPEN) {
    socket.send(JSON.stringify({ weights: currentWeights() }));
  }
}

function inFlight() {
  return camera.sent - camera.answered - camera.dropped;
}

// The newest camera frame, as a JPEG, to the server, when fewer than CAMERA_IN_FLIGHT frames
// wait for their answer.
function sendFrame() {
  const video = $("camera-video");
  const socket = camera.socket;
  if (!camera.on || !socket || socket.readyState !== WebSocket.OPEN) return;
  if (camera.encoding || inFlight() >= CAMERA_IN_FLIGHT) return; // sent after an answer
  if (video.videoWidth === 0 || camera.latestTime === camera.sentTime) {
    waitForFrame();
    return;
  }
  camera.wantFrame = false;
  clearTimeout(camera.frameTimer);
  camera.encoding = true;
  camera.sentTime = camera.latestTime;
  const scale = Math.min(1, CAMERA_WIDTH / video.videoWidth, CAMERA_HEIGHT / video.videoHeight);
  const canvas = camera.canvas;
  canvas.width = Math.round(video.videoWidth * scale);
  canvas.height = Math.round(video.videoHeight * scale);
  canvas.getContext("2d").drawImage(video, 0, 0, canvas.width, canvas.height);
  canvas.toBlob(
    (blob) => {
      camera.encoding = false;
      if (blob && camera.socket === socket && socket.readyState === WebSocket.OPEN) {
        socket.send(blob);
        camera.sent += 1;
        sendFrame(); // room for one more?
      }
    },
    "image/jpeg",
    CAMERA_QUALITY,
  );
}

// Send when the camera gives a new frame, or after CAMERA_FRAME_WAIT_MS.
function waitForFrame() {
  camera.wantFrame = true;
  clearTimeout(camera.frameTimer);
  camera.frameTimer = setTimeout(() => {
    if (!camera.on || !camera.wantFrame) return;
    camera.latestTime = performance.now();
    sendFrame();
  }, CAMERA_FRAME_WAIT_MS);
}

// Called for every new frame of the camera (or as often as the browser can, without
// requestVideoFrameCallback).
function onCameraFrame(now, metadata) {
  if (!camera.on) return;
  const video = $("camera-video");
  camera.latestTime = metadata ? metadata.mediaTime : performance.now();
  if (camera.wantFrame) sendFrame();
  if (video.requestVideoFrameCallback) video.requestVideoFrameCallback(onCameraFrame);
  else setTimeout(() => onCameraFrame(performance.now()), 15);
}

function showCameraFrame(blob) {
  const info = camera.info || {};
  camera.info = null;
  camera.answered += 1;
  camera.dropped = info.dropped || 0;
  const url = URL.createObjectURL(blob);
  const img = $("camera-result");
  img.onload = () => {
    if (camera.url) URL.revokeObjectURL(camera.url);
    if (!camera.on) {
      URL.revokeObjectURL(url);
      return;
    }
    camera.url = url;
    camera.blob = blob;
    img.dataset.frames = String(Number(img.dataset.frames || 0) + 1);
    img.dataset.weights = JSON.stringify(info.weights || null);
    camera.faces = info.faces || 0;
    camera.shown.push(performance.now());
    if (camera.shown.length > 30) camera.shown.shift();
    updateView();
  };
  img.onerror = () => URL.revokeObjectURL(url);
  img.src = url;
  sendFrame();
}

function cameraStatus() {
  const times = camera.shown;
  const fps =
    times.length > 1 ? ((times.length - 1) * 1000) / (times[times.length - 1] - times[0]) : 0;
  const faces = camera.faces === 0 ? "no face in view" : camera.faces === 1 ? "1 face" : `${camera.faces} faces`;
  setStatus(`Camera: ${fps.toFixed(0)} frames/s, ${faces}.`);
}

function cameraError(err) {
  if (err && err.name === "NotAllowedError") {
    return "The camera was not allowed: let this page use the camera (the browser asks, or see its site settings).";
  }
  if (err && (err.name === "NotFoundError" || err.name === "OverconstrainedError")) {
    return "No camera was found.";
  }
  if (err && err.name === "NotReadableError") {
    return "The camera is in use by another program.";
  }
  return `The camera could not be opened${err && err.message ? `: ${err.message}` : ""}.`;
}

async function startCamera() {
  if (!window.isSecureContext || !navigator.mediaDevices || !navigator.mediaDevices.getUserMedia) {
    setStatus(
      "Camera mode needs a secure page: open the app at http://localhost or 127.0.0.1, or over HTTPS.",
      true,
    );
    return;
  }
  const button = $("camera");
  button.disabled = true;
  setStatus("Opening the camera…");
  let stream;
  try {
    stream = await navigator.mediaDevices.getUserMedia({
      video: { width: { ideal: CAMERA_WIDTH }, height: { ideal: CAMERA_HEIGHT } },
      audio: false,
    });
  } catch (err) {
    button.disabled = false;
    setStatus(cameraError(err), true);
    return;
  }
  const video = $("camera-video");
  video.srcObject = stream;
  camera.stream = stream;
  camera.on = true;
  camera.shown = [];
  camera.sentTime = -1;
  camera.sent = camera.answered = camera.dropped = 0;
  camera.encoding = false;
  camera.wantFrame = false;
  $("camera-result").dataset.frames = "0";
  if (state.faces.length > 0) selectFace(ALL_FACES); // the camera's faces are not the photo's
  $("face").disabled = true;
  button.disabled = false;
  button.textContent = "Stop the camera";
  button.setAttribute("aria-pressed", "true");
  $("weights").disabled = false;
  $("toggle").disabled = false;
  $("reset").disabled = false;
  $("download").setAttribute("aria-disabled", "true");
  updateView();
  try {
    await video.play();
  } catch (err) {
    stopCamera();
    setStatus(cameraError(err), true);
    return;
  }
  const scheme = location.protocol === "https:" ? "wss:" : "ws:";
  const socket = new WebSocket(`${scheme}//${location.host}/api/camera`);
  camera.socket = socket;
  socket.binaryType = "blob";
  socket.onopen = () => {
    setStatus("Camera on: waiting for the first frame…");
    sendWeights();
    sendFrame();
  };
  socket.onmessage = (event) => {
    if (typeof event.data === "string") camera.info = JSON.parse(event.data);
    else showCameraFrame(event.data);
  };
  socket.onclose = (event) => {
    if (camera.socket !== socket) return; // stopped on purpose
    stopCamera();
    const reason = event.reason || `the connection to the server was lost (code ${event.code})`;
    setStatus(`Camera stopped: ${reason}`, true);
  };
  camera.statusTimer = setInterval(() => {
    if (camera.shown.length > 0) cameraStatus();
  }, 1000);
  onCameraFrame(performance.now());
}

// The beautified frame shown, as the server sent it (a JPEG), downloaded.
function saveSnapshot() {
  if (!camera.on || camera.blob === null) return;
  const url = URL.createObjectURL(new Blob([camera.blob], { type: "image/jpeg" }));
  const link = document.createElement("a");
  link.href = url;
  link.download = SNAPSHOT_NAME;
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60_000);
}

function stopCamera() {
  if (!camera.on) return;
  camera.on = false;
  const socket = camera.socket;
  camera.socket = null;
  if (socket) socket.close(1000, "camera stopped");
  if (camera.stream) for (const track of camera.stream.getTracks()) track.stop();
  camera.stream = null;
  $("camera-video").srcObject = null;
  clearInterval(camera.statusTimer);
  clearTimeout(camera.frameTimer);
  camera.wantFrame = false;
  if (camera.url) URL.revokeObjectURL(camera.url);
  camera.url = null;
  camera.blob = null;
  $("face").disabled = false;
  const button = $("camera");
  button.textContent = "Use the camera";
  button.setAttribute("aria-pressed", "false");
  const photo = state.id !== null;
  $("weights").disabled = !photo;
  $("toggle").disabled = !photo;
  $("reset").disabled = !photo;
  $("download").setAttribute("aria-disabled", String(!(photo && state.resultFull)));
  updateView();
  setStatus(photo ? "Camera stopped." : "Camera stopped. Choose a photo or use the camera.");
  if (photo) requestRender("full");
}

function init() {
  buildSliders();
  for (const input of partInputs()) {
    input.addEventListener("input", () => {
      showValue(input);
      setPart(input.dataset.part, Number(input.value));
      schedule();
    });
    input.addEventListener("change", settle);
  }
  const all = $("weight-all");
  all.addEventListener("input", () => {
    showValue(all);
    for (const input of partInputs()) {
      input.value = all.value;
      showValue(input);
      setPart(input.dataset.part, Number(all.value));
    }
    schedule();
  });
  $("face").addEventListener("change", (event) => {
    const value = event.target.value;
    selectFace(value === "all" ? ALL_FACES : Number(value));
  });
  $("snapshot").addEventListener("click", saveSnapshot);
  const resized = new ResizeObserver(() => layoutFaces());
  for (const id of ["result", "original", "stage"]) resized.observe($(id));
  all.addEventListener("change", settle);
  $("camera").addEventListener("click", () => {
    if (camera.on) stopCamera();
    else startCamera();
  });
  document.addEventListener("visibilitychange", () => {
    // a hidden page gives its camera slot back to other people
    if (document.hidden && camera.on) {
      stopCamera();
      setStatus("Camera stopped: the page was hidden.");
    }
  });
  $("photo").addEventListener("change", (event) => {
    const file = event.target.files[0];
    if (file) upload(file);
  });
  $("toggle").addEventListener("click", () => {
    state.showOriginal = !state.showOriginal;
    updateView();
  });
  $("reset").addEventListener("click", resetWeights);
}

init();
