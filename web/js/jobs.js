// The page's long jobs (measuring against the reference, the error view, the screenshot): each is a row
// under the frame once it has run 300 ms, saying what runs, for how long and, when known, about how
// long it takes or how much is done, with a bar and a Cancel; its trigger is disabled while it runs,
// and a failure ends it with the server's reason.
import { $, make } from "./dom.js";
import { showError } from "./overlay.js";

export const SHOW_AFTER_MS = 300;  // a job shorter than this shows nothing
const running = new Map();  // name -> job

export function setup() {
  setInterval(() => { for (const job of running.values()) showJob(job); }, 200);
}

// Start the job `name` (one of each name at a time: a new one replaces it). `label` says what runs,
// `trigger` is the id of the button that started it, `cancel()` stops it (no Cancel without one),
// `estimateS` is about how long it takes (null: not known).
export function startJob(name, { label, trigger = null, cancel = null, estimateS = null }) {
  endJob(name);
  const text = make("span");
  const bar = make("i");
  const row = make("div", { class: "job", id: `job_${name}`, hidden: "" }, text, make("div", { class: "bar" }, bar));
  if (cancel) {
    const button = make("button", { type: "button", id: `job_${name}_cancel`, title: `stop ${label}` }, "Cancel");
    button.addEventListener("click", () => { endJob(name); cancel(); });
    row.appendChild(button);
  }
  if (trigger) $(trigger).disabled = true;
  const job = { name, label, trigger, row, text, bar, started: performance.now(), estimateS };
  running.set(name, job);
  $("jobs").appendChild(row);
  return job;
}

export function isRunning(name) {
  return running.has(name);
}

// The job ended; with `failure`, the reason is shown.
export function endJob(name, failure = null) {
  const job = running.get(name);
  if (!job) return;
  running.delete(name);
  job.row.remove();
  if (job.trigger) $(job.trigger).disabled = false;
  if (failure) showError(`${job.label}: ${failure}`);
}

// "1 min 20 s", "12.3 s"
export function duration(seconds) {
  if (seconds < 60) return `${seconds.toFixed(seconds < 10 ? 1 : 0)} s`;
  return `${Math.floor(seconds / 60)} min ${Math.round(seconds % 60)} s`;
}

function showJob(job) {
  const elapsed = (performance.now() - job.started) / 1000;
  job.row.hidden = elapsed * 1000 < SHOW_AFTER_MS;
  let text = `${job.label}… ${duration(elapsed)}`;
  let fraction = null;
  if (job.estimateS) {
    fraction = Math.min(elapsed / job.estimateS, 0.99);
    text += ` of about ${duration(job.estimateS)}`;
  }
  job.text.textContent = text;
  job.bar.parentElement.hidden = fraction === null;
  job.bar.style.width = `${Math.round(100 * (fraction || 0))}%`;
}
