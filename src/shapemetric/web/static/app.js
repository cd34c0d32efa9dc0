// Face beautification page: upload, per-part sliders, before/after, download. No build step.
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

const $ = (id) => document.getElementById(id);
const state = {
  id: null, // session id from POST /api/sessions
  format: "PNG",
  resultUrl: null, // object URL of the displayed result
  timer: null,
  busy: false, // a render request is in flight
  pending: false, // sliders moved while it was
  waiting: 0, // requests showing the waiting bar
  showOriginal: false,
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

function showValue(input) {
  $(`${input.id}-value`).textContent = Number(input.value).toFixed(2);
}

function currentWeights() {
  const weights = {};
  for (const input of partInputs()) weights[input.dataset.part] = Number(input.value);
  return weights;
}

function schedule() {
  clearTimeout(state.timer);
  state.timer = setTimeout(requestRender, DEBOUNCE_MS);
}

// One request at a time; slider moves during a request are coalesced into one more request.
async function requestRender() {
  if (state.busy) {
    state.pending = true;
    return;
  }
  state.busy = true;
  try {
    do {
      state.pending = false;
      await renderOnce();
    } while (state.pending);
  } finally {
    state.busy = false;
  }
}

async function renderOnce() {
  const id = state.id;
  if (id === null) return;
  const weights = currentWeights();
  const query = encodeURIComponent(JSON.stringify(weights));
  const started = performance.now();
  const done = waitNotice(WAIT_NOTICE_MS, "Waiting for the server…");
  try {
    const response = await fetch(`/api/sessions/${encodeURIComponent(id)}/image?weights=${query}`);
    if (!response.ok) throw new Error(await errorMessage(response));
    if (response.status === 204) return; // superseded by a newer request, answered instead
    const blob = await response.blob();
    if (id !== state.id) return; // a new photo was uploaded meanwhile
    await showResult(blob, weights);
    setStatus(`Updated in ${Math.round(performance.now() - started)} ms.`);
  } catch (err) {
    setStatus(err.message, true);
  } finally {
    done();
  }
}

function showResult(blob, weights) {
  const url = URL.createObjectURL(blob);
  const img = $("result");
  return new Promise((resolve) => {
    img.onload = () => {
      if (state.resultUrl) URL.revokeObjectURL(state.resultUrl);
      state.resultUrl = url;
      img.dataset.weights = JSON.stringify(weights);
      const link = $("download");
      link.href = url;
      link.download = `beautified.${EXTENSIONS[state.format] || "png"}`;
      link.setAttribute("aria-disabled", "false");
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
  const hasResult = state.resultUrl !== null;
  $("result").hidden = !hasResult || state.showOriginal;
  $("original").hidden = !hasResult || !state.showOriginal;
  const toggle = $("toggle");
  toggle.setAttribute("aria-pressed", String(state.showOriginal));
  toggle.textContent = state.showOriginal ? "Show after" : "Show before";
}

async function upload(file) {
  state.id = null;
  $("weights").disabled = true;
  $("toggle").disabled = true;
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
  $("original").src = `/api/sessions/${encodeURIComponent(info.id)}/original`;
  $("weights").disabled = false;
  $("toggle").disabled = false;
  await requestRender();
  const faces = info.faces.length === 1 ? "1 face" : `${info.faces.length} faces`;
  if (!$("status").classList.contains("error")) {
    setStatus(`${faces} found in a ${info.width} × ${info.height} photo.`);
  }
}

function init() {
  buildSliders();
  for (const input of partInputs()) {
    input.addEventListener("input", () => {
      showValue(input);
      schedule();
    });
  }
  const all = $("weight-all");
  all.addEventListener("input", () => {
    showValue(all);
    for (const input of partInputs()) {
      input.value = all.value;
      showValue(input);
    }
    schedule();
  });
  $("photo").addEventListener("change", (event) => {
    const file = event.target.files[0];
    if (file) upload(file);
  });
  $("toggle").addEventListener("click", () => {
    state.showOriginal = !state.showOriginal;
    updateView();
  });
}

init();
