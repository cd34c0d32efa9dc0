// Mesh saliency page: upload a mesh, choose a method, poll the map's status, show it in the
// 3D viewer (a page the server makes, in a frame) and offer its downloads. No build step.
"use strict";

const POLL_MS = 300;
const $ = (id) => document.getElementById(id);
const DOWNLOADS = { "download-ply": "saliency.ply", "download-npy": "values.npy", "download-csv": "values.csv" };
let current = null; // id of the map being computed or shown

function say(text, error = false) {
  $("status").textContent = text;
  $("status").className = error ? "error" : "";
}

function waiting(on) {
  $("waiting").hidden = !on;
}

function setDownloads(id, stem) {
  for (const [link, file] of Object.entries(DOWNLOADS)) {
    const a = $(link);
    if (id === null) {
      a.removeAttribute("href");
      a.removeAttribute("download");
      a.setAttribute("aria-disabled", "true");
    } else {
      a.href = `/api/meshes/${id}/${file}`;
      a.download = `${stem}-saliency.${file.split(".").pop()}`;
      a.setAttribute("aria-disabled", "false");
    }
  }
}

async function errorOf(response) {
  try {
    return (await response.json()).error || `HTTP ${response.status}`;
  } catch {
    return `HTTP ${response.status}`;
  }
}

async function loadMethods() {
  const response = await fetch("/api/meshes/methods");
  if (!response.ok) {
    say(await errorOf(response), true);
    return;
  }
  const { methods, default: chosen } = await response.json();
  const select = $("method");
  for (const { name, description } of methods) {
    const option = new Option(`${name}: ${description}`, name, false, name === chosen);
    select.add(option);
  }
  updateButton();
}

function updateButton() {
  $("compute").disabled = !($("mesh").files.length && $("method").value);
}

async function compute() {
  const file = $("mesh").files[0];
  if (!file) return;
  const form = new FormData();
  form.append("mesh", file, file.name);
  form.append("method", $("method").value);
  current = null;
  setDownloads(null);
  $("viewer").hidden = true;
  $("viewer").removeAttribute("src");
  $("compute").disabled = true;
  say(`Uploading ${file.name}…`);
  waiting(true);
  try {
    const response = await fetch("/api/meshes", { method: "POST", body: form });
    if (!response.ok) {
      say(await errorOf(response), true);
      waiting(false);
      return;
    }
    const job = await response.json();
    current = job.id;
    await poll(job.id);
  } catch (error) {
    say(`the server cannot be reached (${error.message})`, true);
    waiting(false);
  } finally {
    updateButton();
  }
}

async function poll(id) {
  while (id === current) {
    const response = await fetch(`/api/meshes/${id}`, { cache: "no-store" });
    if (!response.ok) {
      say(await errorOf(response), true);
      waiting(false);
      return;
    }
    const job = await response.json();
    if (id !== current) return;
    const what = `${job.name}: ${job.vertices} vertices, method ${job.method}`;
    if (job.status === "done") {
      waiting(false);
      say(`${what}, done in ${job.seconds.toFixed(1)} s.`);
      $("status").dataset.state = "done";
      setDownloads(id, job.name.replace(/\.[^.]*$/, "") || "mesh");
      if (job.faces > 0) {
        $("viewer").src = `/api/meshes/${id}/viewer`;
        $("viewer").hidden = false;
      } else {
        say(`${what}, done; a point cloud: download the map to see it.`);
      }
      return;
    }
    if (job.status === "error") {
      waiting(false);
      say(job.error, true);
      return;
    }
    const stage = job.progress;
    const share = stage && (stage.fraction === null ? "done" : `${Math.round(100 * stage.fraction)} %`);
    const done = stage ? `, ${stage.stage} ${share}` : "";
    say(`${what}: ${job.status}${done} (${job.seconds.toFixed(0)} s)…`);
    await new Promise((resolve) => setTimeout(resolve, POLL_MS));
  }
}

$("mesh").addEventListener("change", updateButton);
$("method").addEventListener("change", updateButton);
$("compute").addEventListener("click", compute);
loadMethods();
