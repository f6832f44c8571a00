// The Lab tab in the browser (app/views/lab.py): the steps, their questions, the progress kept in
// this browser, its export and import, and the report.
//
// What is shown comes from three places, and only one of them is put into the page as markup:
// * model.lab -- the lab as the server rendered it (its Markdown as sanitized HTML: no raw HTML,
//   no images, no javascript: links): the step texts, questions, options, hints, worked answers;
// * model.run and the session's messages (verdicts, notices) -- plain text, shown as text;
// * the progress (local storage, or an imported file) -- plain data, validated, shown as text.
// The answers go to this page's own session only (model.send_msg), which checks them against
// the run on screen; nothing is sent anywhere else.

const FORMAT = "inscore-lab-progress";
const VERSION = 1;
const LIMITS = { answer: 200, message: 600, expected: 100, name: 100, params: 80, snippet: 6000,
  label: 120 };

function el(tag, attrs, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === false || v === null || v === undefined) continue;
    if (k === "text") e.textContent = v;
    else if (k === "html") e.innerHTML = v;  // the server's rendered Markdown only
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of kids) if (c !== null && c !== undefined) e.append(c);
  return e;
}

function esc(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;",
    "'": "&#39;" }[c]));
}

const str = (v, n) => (typeof v === "string" ? v.slice(0, n) : null);
const int = (v) => (Number.isInteger(v) && v >= 0 && v < 1e6 ? v : 0);

// ------------------------------------------------------------------------- progress
function emptyProgress(lab) {
  return { format: FORMAT, version: VERSION, lab: lab.id, step: "", name: "", steps: {} };
}

// A progress object from outside (local storage, an imported file) made safe: only this lab's
// steps and questions, every value of the expected type and length. Returns [progress, notes].
function validate(lab, raw) {
  const notes = [];
  if (!raw || typeof raw !== "object" || Array.isArray(raw)) throw new Error("it is not a progress file");
  if (raw.format !== FORMAT) throw new Error(`it is not an inscore lab progress file (format ${JSON.stringify(String(raw.format)).slice(0, 40)})`);
  if (raw.version !== VERSION) throw new Error(`its version ${JSON.stringify(String(raw.version)).slice(0, 20)} is not ${VERSION}`);
  if (raw.lab !== lab.id) throw new Error(`it belongs to another lab (${JSON.stringify(String(raw.lab)).slice(0, 60)}, not ${JSON.stringify(lab.id)})`);
  const out = emptyProgress(lab);
  const steps = new Map(lab.steps.map((s) => [s.id, s]));
  out.name = str(raw.name, LIMITS.name) || "";
  out.step = steps.has(raw.step) ? raw.step : "";
  const rs = raw.steps && typeof raw.steps === "object" ? raw.steps : {};
  for (const [sid, sv] of Object.entries(rs)) {
    const step = steps.get(sid);
    if (!step) { notes.push(`step ${JSON.stringify(sid).slice(0, 40)} is not in this lab`); continue; }
    if (!sv || typeof sv !== "object") continue;
    const st = { q: {} };
    const qs = new Map(step.questions.map((q) => [q.id, q]));
    for (const [qid, a] of Object.entries(sv.q && typeof sv.q === "object" ? sv.q : {})) {
      const q = qs.get(qid);
      if (!q || !a || typeof a !== "object") continue;
      const answer = typeof a.answer === "string" ? a.answer.slice(0, LIMITS.answer)
        : (Number.isInteger(a.answer) && a.answer >= 0 && a.answer < q.options.length ? a.answer : null);
      st.q[qid] = {
        answer, correct: typeof a.correct === "boolean" ? a.correct : null, attempts: int(a.attempts),
        wrong: int(a.wrong), message: str(a.message, LIMITS.message) || "",
        expected: str(a.expected, LIMITS.expected), worked: a.worked === true, locked: a.locked === true,
      };
    }
    const r = sv.run;
    if (r && typeof r === "object") {
      const params = Array.isArray(r.params) ? r.params.slice(0, LIMITS.params)
        .filter((p) => Array.isArray(p) && p.length === 2 && p.every((x) => typeof x === "string"))
        .map((p) => [p[0].slice(0, LIMITS.label), p[1].slice(0, LIMITS.label)]) : [];
      st.run = { params, snippet: str(r.snippet, LIMITS.snippet) || "", when: str(r.when, 40) || "" };
    }
    out.steps[sid] = st;
  }
  return [out, notes];
}

// ------------------------------------------------------------------------- figures kept
// The figures of each step as they were when the student last answered there (PNG data URLs),
// for the report: in IndexedDB (a report of every step's figures would not fit local storage);
// kept in memory where IndexedDB is not offered.
const memoryFigures = new Map();

function db() {
  return new Promise((resolve) => {
    try {
      const r = indexedDB.open("inscore-lab", 1);
      r.onupgradeneeded = () => r.result.createObjectStore("figures");
      r.onsuccess = () => resolve(r.result);
      r.onerror = () => resolve(null);
    } catch (e) { resolve(null); }
  });
}

async function putFigures(key, figs) {
  memoryFigures.set(key, figs);
  const d = await db();
  if (!d) return;
  await new Promise((ok) => {
    const tx = d.transaction("figures", "readwrite");
    tx.objectStore("figures").put(figs, key);
    tx.oncomplete = tx.onerror = tx.onabort = () => ok();
  });
  d.close();
}

async function getFigures(key) {
  const d = await db();
  if (!d) return memoryFigures.get(key) || null;
  const got = await new Promise((ok) => {
    const r = d.transaction("figures").objectStore("figures").get(key);
    r.onsuccess = () => ok(r.result || null);
    r.onerror = () => ok(null);
  });
  d.close();
  return got || memoryFigures.get(key) || null;
}

async function clearFigures(prefix) {
  for (const k of [...memoryFigures.keys()]) if (k.startsWith(prefix)) memoryFigures.delete(k);
  const d = await db();
  if (!d) return;
  await new Promise((ok) => {
    const tx = d.transaction("figures", "readwrite");
    const store = tx.objectStore("figures");
    const r = store.openCursor();
    r.onsuccess = () => {
      const c = r.result;
      if (!c) return;
      if (String(c.key).startsWith(prefix)) c.delete();
      c.continue();
    };
    tx.oncomplete = tx.onerror = tx.onabort = () => ok();
  });
  d.close();
}

// A PNG data URL and nothing else (it goes into the report's markup as an attribute).
function isDataPng(s) { return typeof s === "string" && /^data:image\/png;base64,[A-Za-z0-9+/]+=*$/.test(s); }

// ------------------------------------------------------------------------- the component
export function render({ model }) {
  const lab = model.lab;
  const KEY = `inscore-lab/${lab.id}`;
  const FIGS = `${lab.id}|`;
  const steps = lab.steps;
  const byId = new Map(steps.map((s) => [s.id, s]));
  let uid = 0;
  const id = (p) => `lab-${p}-${++uid}`;

  // ---- progress in local storage
  let progress = emptyProgress(lab);
  try {
    const raw = localStorage.getItem(KEY);
    if (raw) progress = validate(lab, JSON.parse(raw))[0];
  } catch (e) { progress = emptyProgress(lab); }
  function save() {
    progress.updated = new Date().toISOString();
    try { localStorage.setItem(KEY, JSON.stringify(progress)); } catch (e) { say("Your browser did not keep the progress (its storage is full or off): export it to keep it."); }
  }
  const stepState = (sid) => (progress.steps[sid] = progress.steps[sid] || { q: {} });
  const answerState = (sid, qid) => {
    const st = stepState(sid);
    return (st.q[qid] = st.q[qid] || { answer: null, correct: null, attempts: 0, wrong: 0, message: "",
      expected: null, worked: false, locked: false });
  };

  // ---- the frame
  const root = el("section", { class: "lab", "aria-labelledby": "lab-title" });
  const live = el("div", { class: "sr-only", role: "status", "aria-live": "polite" });
  function say(text) { live.textContent = ""; setTimeout(() => { live.textContent = text; }, 50); }
  const score = el("p", { class: "lab-score" });
  root.append(el("div", { class: "lab-head" }, el("h2", { id: "lab-title", text: lab.title }), score), live);
  if (lab.text) {
    const intro = el("details", { class: "lab-intro" }, el("summary", { text: "About this lab" }),
      el("div", { class: "md", html: lab.text }));
    intro.open = !localStorage.getItem(KEY) && !window.matchMedia("(max-width: 900px)").matches;
    root.append(intro);
  }
  const nav = el("ol", { class: "lab-steps" });
  root.append(el("nav", { "aria-label": "Steps of the lab" }, nav));
  const article = el("article", { class: "lab-step", "aria-labelledby": "lab-step-title" });
  root.append(article);

  const text = el("div", { class: "lab-text" });
  const controlsBox = el("div", { class: "lab-controls" });
  const figsBox = el("div", { class: "lab-figs" });
  const qBox = el("div", { class: "lab-questions" });
  const stepNav = el("div", { class: "lab-next" });
  article.append(text, controlsBox, figsBox, qBox, stepNav);
  const controlsChild = model.get_child("controls");
  const figuresChild = model.get_child("figures");
  const controlsTitle = el("h4", { text: "This step's controls" });
  controlsBox.append(controlsTitle, controlsChild);
  figsBox.append(figuresChild);

  // ---- tools: report, export, import, snippet
  const msg = el("p", { class: "lab-msg", role: "status", "aria-live": "polite" });
  const nameIn = el("input", { type: "text", id: "lab-name", maxlength: String(LIMITS.name), autocomplete: "name",
    value: progress.name || "" });
  nameIn.addEventListener("change", () => { progress.name = nameIn.value.slice(0, LIMITS.name); save(); });
  const fileIn = el("input", { type: "file", id: "lab-import", accept: ".json,application/json", class: "lab-file" });
  fileIn.addEventListener("change", () => { if (fileIn.files && fileIn.files[0]) void importFile(fileIn.files[0]); });
  const tools = el("section", { class: "lab-tools", "aria-labelledby": "lab-tools-title" },
    el("h3", { id: "lab-tools-title", text: "Your progress and report" }),
    el("p", { class: "lab-small", text: "Your answers are kept in this browser only. Export them to move to another browser; the report is one HTML file to hand in (it opens offline)." }),
    el("div", { class: "lab-row" }, el("label", { for: "lab-name", text: "Name on the report" }), nameIn),
    el("div", { class: "lab-row" },
      el("button", { type: "button", class: "primary", onclick: () => void downloadReport(), text: "Download the report (HTML)" }),
      el("button", { type: "button", onclick: exportProgress, text: "Export progress (JSON)" }),
      fileIn, el("label", { for: "lab-import", class: "lab-button", text: "Import progress (JSON)" }),
      el("button", { type: "button", onclick: () => void clearProgress(), text: "Clear my answers" })),
    msg);
  const code = el("code", { id: "lab-snippet" });
  const copy = el("button", { type: "button", text: "Copy the code", onclick: () => void copySnippet() });
  const snippet = el("section", { class: "lab-snippet", "aria-labelledby": "lab-snippet-title" },
    el("h3", { id: "lab-snippet-title", text: "Reproduce this run in Python" }),
    el("p", { class: "lab-small", text: "The inscore calls that recreate the numbers of the run on screen (its scenario, tuning, filter and seed)." }),
    el("pre", { tabindex: "0", "aria-labelledby": "lab-snippet-title" }, code), copy);
  root.append(tools, snippet);

  // ---- the steps' list
  const stepNo = (sid) => steps.findIndex((s) => s.id === sid);
  function stepDone(s) {
    const st = progress.steps[s.id];
    const right = s.questions.filter((q) => st && st.q[q.id] && st.q[q.id].correct === true).length;
    return [right, s.questions.length];
  }
  function drawNav() {
    nav.replaceChildren();
    let right = 0, all = 0;
    steps.forEach((s, i) => {
      const [r, n] = stepDone(s);
      right += r; all += n;
      const done = n > 0 && r === n;
      const label = `Step ${i + 1}: ${s.title} (${r} of ${n} right)`;
      const b = el("button", { type: "button", class: done ? "done" : "", "aria-label": label, title: label,
        "aria-current": s.id === current ? "step" : false, onclick: () => go(s.id, true) },
        el("span", { "aria-hidden": "true", text: `${i + 1}${done ? " ✓" : ""}` }));
      nav.append(el("li", {}, b));
    });
    score.textContent = `${right} of ${all} questions right`;
  }

  // ---- one step
  let current = "";
  const qViews = new Map();  // question id -> {draw, q}

  function go(sid, focus) {
    if (!byId.has(sid)) sid = steps.length ? steps[0].id : "";
    current = sid;
    // the step's figures and controls (made on its first visit, kept in the page) show at once
    for (const c of [figuresChild, controlsChild]) if (c) c.setAttribute("data-step", sid);
    progress.step = sid;
    save();
    if (model.step !== sid) model.step = sid;
    drawStep(focus);
  }

  function drawStep(focus) {
    const s = byId.get(current);
    drawNav();
    text.replaceChildren();
    qBox.replaceChildren();
    stepNav.replaceChildren();
    qViews.clear();
    if (!s) return;
    const i = stepNo(s.id);
    const h = el("h3", { id: "lab-step-title", tabindex: "-1", text: `Step ${i + 1} of ${steps.length}: ${s.title}` });
    const actions = el("div", { class: "lab-row" },
      el("button", { type: "button", class: "primary", text: "Set up this step",
        onclick: () => { say(`Setting up step ${i + 1}.`); model.send_msg({ action: "setup", step: s.id }); } }));
    if (s.tab) {
      actions.append(el("button", { type: "button", text: `Open the full tab: ${s.tab}`,
        onclick: () => model.send_msg({ action: "open", step: s.id }) }));
    }
    runLine = el("p", { class: "lab-run", "aria-live": "polite" });
    text.append(h, el("div", { class: "md", html: s.text }), actions, runLine);
    controlsTitle.hidden = !s.controls.length;
    controlsBox.hidden = !s.controls.length;
    if (s.questions.length) qBox.append(el("h4", { text: s.questions.length > 1 ? "Questions" : "Question" }));
    s.questions.forEach((q, j) => qBox.append(question(s, q, j)));
    if (i > 0) stepNav.append(el("button", { type: "button", text: `← Step ${i}`, "aria-label": `Previous step: ${steps[i - 1].title}`, onclick: () => go(steps[i - 1].id, true) }));
    if (i + 1 < steps.length) stepNav.append(el("button", { type: "button", text: `Step ${i + 2} →`, "aria-label": `Next step: ${steps[i + 1].title}`, onclick: () => go(steps[i + 1].id, true) }));
    drawRun();
    if (focus) h.focus();
  }

  let runLine = el("p");
  function drawRun() {
    const r = model.run || {};
    code.textContent = r.snippet || "";
    if (!runLine || r.step !== current) return;
    const changed = Array.isArray(r.changed) ? r.changed : [];
    runLine.textContent = changed.length === 0 ? "Your run: this step's setup."
      : `Your run differs from this step's setup in: ${changed.slice(0, 8).join(", ")}${changed.length > 8 ? ", ..." : ""}.`;
  }

  // ---- questions
  function question(s, q, j) {
    const a = answerState(s.id, q.id);
    const ask = id("ask");
    const box = el(q.kind === "numeric" ? "section" : "fieldset", { class: `q q-${q.kind}`, "aria-labelledby": ask });
    const kind = { numeric: "a number", choice: "choose one", prediction: "a prediction" }[q.kind];
    box.append(el("div", { id: ask, class: "q-ask" },
      el("span", { class: "q-num", text: `Question ${j + 1} (${kind}). ` }), el("div", { class: "md", html: q.ask })));
    const feedback = el("div", { class: "q-feedback", role: "status", "aria-live": "polite" });
    const hint = el("div", { class: "q-hint", hidden: true }, el("strong", { text: "Hint: " }), el("div", { class: "md", html: q.hint }));
    const workedId = id("worked");
    const worked = el("div", { class: "q-worked", id: workedId, hidden: true },
      el("strong", { text: "Worked answer: " }), el("div", { class: "md", html: q.worked }));
    const workedValue = el("p", { class: "q-value" });
    worked.append(workedValue);
    const workedBtn = el("button", { type: "button", class: "link", "aria-expanded": "false", "aria-controls": workedId,
      text: "Show the worked answer" });
    workedBtn.addEventListener("click", () => {
      a.worked = !a.worked || worked.hidden;
      save();
      draw();
      if (!worked.hidden) say("The worked answer is shown below the question.");
    });
    let input = null, radios = [];
    const act = el("button", { type: "button", class: "primary" });
    if (q.kind === "numeric") {
      const inId = id("in");
      const tolId = id("tol");
      input = el("input", { id: inId, type: "text", inputmode: "decimal", autocomplete: "off", spellcheck: "false",
        maxlength: String(LIMITS.answer), "aria-describedby": `${ask} ${tolId}` });
      input.addEventListener("keydown", (e) => { if (e.key === "Enter") { e.preventDefault(); act.click(); } });
      act.textContent = "Check";
      box.append(el("div", { class: "lab-row" }, el("label", { for: inId, text: "Your answer" }), input, act,
        el("span", { id: tolId, class: "lab-small", text: `(checked ${q.tolerance || "against your run"} of your run's value)` })));
      act.addEventListener("click", () => {
        const v = input.value.trim();
        if (!v) { feedback.textContent = "Type a number first."; input.focus(); return; }
        a.answer = v.slice(0, LIMITS.answer);
        a.attempts += 1;
        a.pending = true;
        save();
        feedback.textContent = "Checking against your run…";
        model.send_msg({ action: "check", step: s.id, question: q.id, answer: a.answer });
      });
    } else {
      const name = id("opt");
      const opts = el("div", { class: "q-options" });
      radios = q.options.map((o, k) => {
        const r = el("input", { type: "radio", name, value: String(k), id: `${name}-${k}` });
        opts.append(el("label", { for: `${name}-${k}`, class: "q-opt" }, r, el("span", { html: o.text })));
        return r;
      });
      box.append(opts);
      act.textContent = q.kind === "choice" ? "Check" : "Lock in my prediction and make the change";
      const row = el("div", { class: "lab-row" }, act);
      box.append(row);
      act.addEventListener("click", () => {
        const k = radios.findIndex((r) => r.checked);
        if (k < 0) { feedback.textContent = "Choose an option first."; (radios[0] || act).focus(); return; }
        if (q.kind === "prediction" && a.locked && a.correct !== null) {  // predict again: from the step's run
          a.locked = false; a.correct = null; a.message = ""; save();
          model.send_msg({ action: "setup", step: s.id });
          say("The step is set up again: make your prediction.");
          draw();
          return;
        }
        a.answer = k;
        a.attempts += 1;
        a.pending = true;
        if (q.kind === "prediction") {
          a.locked = true;
          a.correct = null;
          a.message = "";
          feedback.textContent = `Locked in: “${q.options[k].text.replace(/<[^>]*>/g, "")}”. Running the change…`;
          model.send_msg({ action: "predict", step: s.id, question: q.id, answer: k });
          waitFor(s.id, q.id);
        } else {
          feedback.textContent = "Checking…";
          model.send_msg({ action: "check", step: s.id, question: q.id, answer: k });
        }
        save();
        draw(true);
      });
    }
    box.append(feedback, hint, el("div", { class: "lab-row" }, workedBtn), worked);

    function draw(keepFeedback) {
      if (input && a.answer !== null && input.value === "") input.value = String(a.answer);
      radios.forEach((r, k) => {
        r.checked = a.answer === k;
        r.disabled = q.kind === "prediction" && a.locked;
      });
      if (q.kind === "prediction") {
        act.textContent = a.locked && a.correct !== null ? "Predict again (sets up the step first)"
          : "Lock in my prediction and make the change";
        act.disabled = a.locked && a.correct === null && !!a.pending;
      }
      if (!keepFeedback) {
        feedback.replaceChildren();
        if (a.correct !== null) {
          feedback.append(el("strong", { text: a.correct ? "✓ Right. " : "✗ Not yet. " }),
            document.createTextNode(a.message || ""));
          if (q.kind === "choice" && Number.isInteger(a.answer) && q.options[a.answer] && q.options[a.answer].feedback) {
            feedback.append(el("div", { class: "md", html: q.options[a.answer].feedback }));
          }
        }
      }
      hint.hidden = !(a.correct === false && a.wrong >= 2 && q.hint);
      worked.hidden = !a.worked;
      workedBtn.setAttribute("aria-expanded", String(!!a.worked));
      workedBtn.textContent = a.worked ? "Hide the worked answer" : "Show the worked answer";
      workedValue.textContent = a.expected ? (q.kind === "numeric" ? `On your run the engine's value is ${a.expected}.`
        : `On your run: “${a.expected}”.`) : "";
    }
    draw();
    qViews.set(q.id, { draw, q, feedback, hint });
    return box;
  }

  const waits = new Map();
  function waitFor(sid, qid) {
    clearTimeout(waits.get(`${sid}/${qid}`));
    waits.set(`${sid}/${qid}`, setTimeout(() => {
      const a = answerState(sid, qid);
      if (!a.pending) return;
      a.pending = false;
      a.locked = false;
      save();
      const v = sid === current && qViews.get(qid);
      if (v) {
        v.draw();
        v.feedback.textContent = "The change's run did not come (see the message at the top of the page). Press “Set up this step” and predict again.";
      }
    }, 20000));
  }

  // ---- the session's messages
  // the session's messages: model.inbox, each numbered; the newer than the last handled
  let handled = Math.max(0, ...(model.inbox || []).map((m) => (Number.isInteger(m && m.n) ? m.n : 0)));
  model.on("inbox", () => {
    for (const m of model.inbox || []) {
      if (!m || !Number.isInteger(m.n) || m.n <= handled) continue;
      handled = m.n;
      onMessage(m);
    }
  });
  function onMessage(m) {
    if (!m || typeof m !== "object" || !byId.has(m.step)) return;
    if (m.type === "notice") {
      const v = m.step === current && qViews.get(m.question);
      const a = m.question ? answerState(m.step, m.question) : null;
      if (a) { a.pending = false; if (a.correct === null) a.locked = false; save(); }
      if (v) { v.draw(); v.feedback.textContent = String(m.message || ""); }
      else say(String(m.message || ""));
      if (!v) msg.textContent = String(m.message || "");
      return;
    }
    if (m.type !== "verdict") return;
    const s = byId.get(m.step);
    const q = s.questions.find((x) => x.id === m.question);
    if (!q) return;
    const a = answerState(m.step, m.question);
    a.pending = false;
    a.correct = m.correct === true;
    a.message = String(m.message || "").slice(0, LIMITS.message);
    a.expected = m.expected == null ? null : String(m.expected).slice(0, LIMITS.expected);
    if (!a.correct) a.wrong += 1;
    clearTimeout(waits.get(`${m.step}/${m.question}`));
    const st = stepState(m.step);
    const r = model.run || {};
    if (r.step === m.step) st.run = { params: r.params || [], snippet: r.snippet || "", when: new Date().toISOString() };
    save();
    const v = m.step === current && qViews.get(m.question);
    if (v) v.draw();
    drawNav();
    const hintNow = !a.correct && a.wrong >= 2 && q.hint ? " A hint is shown below." : "";
    if (!v) say(`${a.correct ? "Right." : "Not yet."} ${a.message}${hintNow}`);  // else: its feedback (live)
    else if (hintNow) say(hintNow.trim());
    if (m.step === current) void capture(m.step);
  }

  model.on("run", drawRun);
  model.on("step", () => { if (model.step && model.step !== current && byId.has(model.step)) go(model.step, false); });

  // ---- figures for the report
  async function capture(sid) {
    const r = model.run || {};
    if (r.step !== sid || !window.inscoreFigures || !Array.isArray(r.figures)) return;
    // the run's data arrives with the verdict: let the figures take it and repaint (their
    // ranges follow the data on the next paint) before they are exported
    await new Promise((ok) => requestAnimationFrame(() => requestAnimationFrame(() => setTimeout(ok, 250))));
    const out = [];
    for (const f of r.figures) {
      try {
        const png = await window.inscoreFigures.image(f.id, "png", false);
        const v = window.inscoreFigures.view(f.id);
        const label = v && v.el ? (v.el.getAttribute("aria-label") || "") : "";
        if (isDataPng(png)) out.push({ name: f.name, title: String(f.title || f.name), label, png });
      } catch (e) { /* a figure not drawn now: the report says so */ }
    }
    if (out.length) await putFigures(`${FIGS}${sid}`, { when: new Date().toISOString(), figures: out });
  }

  // ---- export, import, clear
  function exportProgress() {
    const blob = new Blob([JSON.stringify({ ...progress, saved: new Date().toISOString() }, null, 1)],
      { type: "application/json" });
    const a = el("a", { href: URL.createObjectURL(blob), download: `inscore-lab-${lab.id}-progress.json` });
    document.body.append(a);
    a.click();
    a.remove();
    msg.textContent = "Progress exported (a JSON file in your downloads).";
  }

  async function importFile(file) {
    try {
      if (file.size > 2e6) throw new Error("it is larger than 2 MB");
      const [p, notes] = validate(lab, JSON.parse(await file.text()));
      progress = p;
      save();
      nameIn.value = progress.name || "";
      go(progress.step || current, false);
      msg.textContent = `Progress imported from ${file.name.slice(0, 80)}.${notes.length ? " Left out: " + notes.slice(0, 5).join("; ") + "." : ""}`;
    } catch (e) {
      msg.textContent = `That file was not imported: ${String(e && e.message ? e.message : e).slice(0, 200)}.`;
    }
    fileIn.value = "";
  }

  async function clearProgress() {
    if (!confirm("Clear every answer of this lab from this browser? (Export them first to keep a copy.)")) return;
    progress = emptyProgress(lab);
    save();
    await clearFigures(FIGS);
    go(current, false);
    msg.textContent = "Your answers of this lab were cleared.";
  }

  async function copySnippet() {
    const t = code.textContent;
    try {
      await navigator.clipboard.writeText(t);
      say("The code is copied.");
    } catch (e) {
      const range = document.createRange();
      range.selectNodeContents(code);
      const sel = (code.getRootNode().getSelection ? code.getRootNode() : window).getSelection();
      sel.removeAllRanges();
      sel.addRange(range);
      say("The code is selected: copy it with Ctrl+C.");
    }
  }

  // ---- the report
  function withoutLinks(html) {  // the report has no URL: a link becomes its text
    const t = document.createElement("template");
    t.innerHTML = html;
    for (const a of t.content.querySelectorAll("a")) a.replaceWith(...a.childNodes);
    return t.innerHTML;
  }

  async function downloadReport() {
    msg.textContent = "Assembling the report…";
    await capture(current);
    const parts = [];
    let right = 0, all = 0;
    for (const [i, s] of steps.entries()) {
      const st = progress.steps[s.id] || { q: {} };
      const figs = await getFigures(`${FIGS}${s.id}`);
      const rows = (st.run && st.run.params || []).map(([k, v]) => `<tr><th scope="row">${esc(k)}</th><td>${esc(v)}</td></tr>`).join("");
      const qs = s.questions.map((q, j) => {
        const a = st.q[q.id] || {};
        all += 1;
        if (a.correct === true) right += 1;
        let answer = "no answer";
        if (typeof a.answer === "string") answer = a.answer;
        else if (Number.isInteger(a.answer) && q.options[a.answer]) answer = q.options[a.answer].text.replace(/<[^>]*>/g, "");
        const verdict = a.correct === true ? "✓ right" : a.correct === false ? "✗ not right" : "not checked";
        return `<div class="q"><p class="ask"><b>Question ${j + 1}.</b></p>${withoutLinks(q.ask)}
<p class="answer"><b>Answer:</b> <span class="a" data-question="${esc(s.id + "/" + q.id)}">${esc(answer)}</span> — <b class="verdict">${esc(verdict)}</b>${a.attempts ? ` (${a.attempts} attempt${a.attempts > 1 ? "s" : ""}${a.worked ? ", worked answer seen" : ""})` : ""}</p>
${a.message ? `<p class="msg">${esc(a.message)}</p>` : ""}${a.expected ? `<p class="msg">The engine's value on that run: ${esc(a.expected)}</p>` : ""}</div>`;
      }).join("\n");
      const figures = figs && Array.isArray(figs.figures) ? figs.figures.filter((f) => isDataPng(f.png)).map((f) =>
        `<figure><img src="${f.png}" alt="${esc(f.label || f.title)}"><figcaption>${esc(f.title)}</figcaption></figure>`).join("\n")
        : (s.figures.length ? `<p class="none">No figure kept: answer a question of this step to keep its figures.</p>` : "");
      parts.push(`<section class="step" id="step-${esc(s.id)}"><h2>Step ${i + 1}: ${esc(s.title)}</h2>
${withoutLinks(s.text)}
${rows ? `<h3>Parameters of the run</h3><table><tbody>${rows}</tbody></table><p class="small">The step's fields and every field not at the lab's value; the others are the lab's values.</p>` : `<p class="none">No run recorded for this step.</p>`}
${figures ? `<h3>Figures</h3>${figures}` : ""}
${qs ? `<h3>Answers</h3>${qs}` : ""}
${st.run && st.run.snippet ? `<h3>Reproduce in Python</h3><pre>${esc(st.run.snippet)}</pre>` : ""}
</section>`);
    }
    const who = progress.name ? ` by ${esc(progress.name)}` : "";
    const when = new Date().toISOString().slice(0, 16).replace("T", " ");
    const html = `<!doctype html>
<html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1">
<title>${esc(lab.title)}: report${who}</title>
<style>
body { font: 15px/1.45 system-ui, sans-serif; color: #1a1a1a; max-width: 60rem; margin: 1rem auto; padding: 0 1rem; }
h1 { font-size: 1.5rem; } h2 { font-size: 1.25rem; border-top: 2px solid #0072b2; padding-top: .5rem; margin-top: 2rem; }
h3 { font-size: 1.05rem; } table { border-collapse: collapse; font-size: 14px; }
th, td { border-bottom: 1px solid #ddd; padding: 2px 10px; text-align: left; } th { font-weight: 600; }
figure { margin: .5rem 0; } img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption, .small { font-size: 13px; color: #4a4a4a; } .none { color: #4a4a4a; font-style: italic; }
pre { background: #f6f8fa; padding: .5rem; overflow-x: auto; font-size: 13px; white-space: pre-wrap; }
.q { border-left: 3px solid #ddd; padding-left: .75rem; margin: .75rem 0; } .msg { color: #333; }
</style></head><body><main>
<h1>${esc(lab.title)}: report${who}</h1>
<p>${esc(when)} UTC · ${right} of ${all} questions right · made by the inscore dashboard's Lab tab from the answers kept in the browser.</p>
${parts.join("\n")}
</main></body></html>
`;
    const blob = new Blob([html], { type: "text/html" });
    const a = el("a", { href: URL.createObjectURL(blob), download: `inscore-lab-${lab.id}-report.html` });
    document.body.append(a);
    a.click();
    a.remove();
    msg.textContent = `The report is downloaded (${right} of ${all} questions right).`;
  }

  // ---- start: the step of the last visit (local storage), else the server's
  const start = byId.has(progress.step) ? progress.step : (byId.has(model.step) ? model.step : (steps[0] || {}).id);
  go(start || "", false);
  // A phone: the step (its list, text, figures, controls) is what the tab opens on; the page's
  // header and the tab headers are a scroll up.
  if (window.matchMedia("(max-width: 900px)").matches) {
    const toStep = () => { if (root.isConnected) nav.scrollIntoView({ block: "start" }); };
    requestAnimationFrame(() => requestAnimationFrame(toStep));
  }
  return root;
}
