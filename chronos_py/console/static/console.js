// The experimenter's console page: renders the state pushed over /ws (GET /api/state at load),
// posts controls and participant information to the JSON API. No external libraries.
"use strict";
(function () {
  const TOKEN = new URLSearchParams(location.search).get("token") || "";
  const $ = (id) => document.getElementById(id);
  let last = null;
  let infoPidChosen = null;

  function fmt(x, nd) { return x === null || x === undefined ? "-" : Number(x).toFixed(nd); }
  function esc(s) { return String(s).replace(/[&<>"']/g, (c) => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;"}[c])); }
  // a clock offset in ms; a client stamping with its monotonic clock (not the epoch) is off by
  // decades, shown in seconds
  function offset(ms) {
    if (ms === null || ms === undefined) return "-";
    return Math.abs(ms) < 1e5 ? Number(ms).toFixed(1) : (ms / 1000).toFixed(0) + " s";
  }
  function ago(s) { if (s === null || s === undefined) return ""; return s < 60 ? s.toFixed(0) + " s" : (s / 60).toFixed(1) + " min"; }

  async function api(path, body) {
    const opt = { headers: { "Authorization": "Bearer " + TOKEN } };
    if (body !== undefined) { opt.method = "POST"; opt.headers["Content-Type"] = "application/json"; opt.body = JSON.stringify(body); }
    const r = await fetch(path, opt);
    let data = null;
    try { data = await r.json(); } catch (e) { data = { error: "HTTP " + r.status }; }
    return { ok: r.ok, status: r.status, data: data };
  }

  function renderSession(s) {
    $("session").textContent = s.session ? "session " + s.session : "";
    $("protocol").textContent = s.protocol || "(free session)";
    $("state").textContent = s.state;
    $("paused-flag").textContent = s.paused && s.state !== "paused" ? "(pauses after this trial)" : "";
    const t = s.trial || {};
    $("trial").textContent = t.index ? t.index + " of " + (t.of || "?") : "-";
    $("condition").textContent = t.condition || "-";
    let time = "-";
    if (t.remaining_s !== null && t.remaining_s !== undefined) time = fmt(t.remaining_s, 0) + " s left";
    if (t.elapsed_s !== null && t.elapsed_s !== undefined) time += (time === "-" ? "" : ", ") + fmt(t.elapsed_s, 0) + " s elapsed";
    $("time").textContent = time.replace(/^-, /, "");
    $("order").textContent = fmt(s.r_net, 3) + " / " + fmt(s.r_tot, 3);
    $("missed").textContent = s.missed_deadlines === null ? "-" : s.missed_deadlines;
    $("schedule").innerHTML = (s.schedule || []).map((e) =>
      '<li class="' + esc(e.status) + '" title="trial ' + (e.index + 1) + ": " + esc(e.status) + '">' + esc(e.condition) + "</li>").join("");
  }

  function renderParticipants(s) {
    const rows = (s.participants || []).map((p) => {
      const info = p.info || {};
      const infoText = Object.keys(info).map((k) => esc(k) + "=" + esc(info[k])).join(", ");
      const rej = p.rejected ? p.rejected + (p.last_rejection ? " (" + esc(p.last_rejection) + ")" : "") : "0";
      const moving = p.present ? (p.moving ? '<span class="yes">yes</span>' : '<span class="no">no</span>') : "-";
      const ans = p.answered || "-";
      return '<tr data-pid="' + p.id + '" class="' + (p.present ? "present" : "absent") + '">' +
        "<td>" + p.id + (p.link ? ' <a class="plink" href="' + esc(p.link) + '" target="_blank" rel="noreferrer" title="the participant\'s link (--web)">link</a>' : "") + "</td>" +
        '<td class="' + (p.present ? "yes" : "no") + '">' + (p.present ? "present" : "absent") +
        (p.since_s !== null ? " <small>" + ago(p.since_s) + "</small>" : "") + "</td>" +
        "<td>" + esc(p.instance || "-") + (p.device ? " <small>" + esc(p.device) + "</small>" : "") + "</td>" +
        "<td>" + fmt(p.rtt_ms, 1) + "</td><td>" + offset(p.offset_ms) + "</td>" +
        '<td class="samples">' + fmt(p.samples_hz, 1) + "</td>" +
        "<td>" + rej + "</td>" +
        '<td title="amplitude ' + fmt(p.amplitude, 2) + '">' + moving + "</td>" +
        "<td>" + fmt(p.solo_omega, 2) + "</td>" +
        '<td class="' + esc(ans) + '">' + esc(ans) + "</td>" +
        "<td>" + infoText + "</td></tr>";
    });
    $("participants").querySelector("tbody").innerHTML = rows.join("");
  }

  function renderMeans(s) {
    const m = s.condition_means || {};
    $("means").querySelector("tbody").innerHTML = Object.keys(m).map((c) =>
      "<tr><td>" + esc(c) + "</td><td>" + fmt(m[c].r_net, 3) + "</td><td>" + fmt(m[c].r_tot, 3) + "</td><td>" + m[c].trials + "</td></tr>").join("");
  }

  function renderLog(s) {
    const ev = (s.events || []).slice().reverse();
    $("log").innerHTML = ev.map((e) => {
      const t = new Date(e.t_ns / 1e6).toLocaleTimeString();
      return '<li class="' + esc(e.kind) + '"><span class="t">' + t + '</span> <span class="kind">' + esc(e.kind) + "</span> " +
        (e.pid !== null && e.pid !== undefined ? "p" + e.pid + " " : "") + esc(e.text) +
        (e.reason ? " <em>(" + esc(e.reason) + ")</em>" : "") + "</li>";
    }).join("");
  }

  function plot(s) {
    const c = $("plot"), ctx = c.getContext("2d");
    const W = c.width = c.clientWidth || 640, H = c.height = c.clientHeight || 220;
    ctx.clearRect(0, 0, W, H);
    const L = 34, B = 20, T = 8, R = 8, pw = W - L - R, ph = H - T - B;
    const h = s.r_history || [];
    const t = s.trial || {};
    const planned = (t.elapsed_s || 0) + (t.remaining_s || 0);
    const tmax = Math.max(5, planned, h.length ? h[h.length - 1][0] : 0);
    ctx.strokeStyle = "#d5d9df"; ctx.fillStyle = "#66707c"; ctx.font = "11px sans-serif"; ctx.lineWidth = 1;
    for (let i = 0; i <= 4; i++) {
      const y = T + ph - ph * i / 4;
      ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(L + pw, y); ctx.stroke();
      ctx.fillText((i / 4).toFixed(2), 2, y + 4);
    }
    ctx.fillText("0 s", L, H - 4); ctx.fillText(tmax.toFixed(0) + " s", L + pw - 28, H - 4);
    const css = getComputedStyle(document.documentElement);
    // r_tot first and wider, so that r_net stays visible where they coincide (no avatar)
    [[2, css.getPropertyValue("--tot"), 4], [1, css.getPropertyValue("--net"), 2]].forEach(([k, col, w]) => {
      ctx.strokeStyle = col.trim() || "#000"; ctx.lineWidth = w; ctx.beginPath();
      let pen = false;
      for (const p of h) {
        if (p[k] === null) { pen = false; continue; }
        const x = L + pw * p[0] / tmax, y = T + ph * (1 - p[k]);
        if (pen) ctx.lineTo(x, y); else ctx.moveTo(x, y);
        pen = true;
      }
      ctx.stroke();
    });
  }

  function renderInfoForm(s) {
    const sel = $("info-pid");
    const ids = (s.participants || []).map((p) => p.id);
    if (sel.dataset.ids !== ids.join(",")) {
      sel.innerHTML = ids.map((i) => '<option value="' + i + '">' + i + "</option>").join("");
      sel.dataset.ids = ids.join(",");
      if (infoPidChosen !== null) sel.value = infoPidChosen;
    }
    const box = $("info-fields");
    const fields = s.participant_fields || [];
    if (box.dataset.fields !== fields.join(",")) {
      box.innerHTML = fields.map((f) => '<label>' + esc(f) + ' <input data-field="' + esc(f) + '" maxlength="200"></label>').join("");
      box.dataset.fields = fields.join(",");
    }
  }

  function render(s) {
    last = s;
    renderSession(s); renderParticipants(s); renderMeans(s); renderLog(s); plot(s); renderInfoForm(s);
    document.body.dataset.state = s.state;
  }

  // ---- controls: confirmation dialog with an optional reason
  let pending = null;
  document.querySelectorAll("button[data-action]").forEach((b) => b.addEventListener("click", () => {
    pending = b.dataset.action;
    $("control-result").textContent = ""; $("control-result").className = "result";
    $("confirm-text").textContent = "Really " + b.textContent + "?";
    $("confirm-reason").value = "";
    $("confirm").showModal();
  }));
  $("confirm").addEventListener("close", async () => {
    if ($("confirm").returnValue !== "ok" || !pending) { pending = null; return; }
    const action = pending; pending = null;
    const r = await api("api/control", { action: action, reason: $("confirm-reason").value });
    const out = $("control-result");
    out.className = "result " + (r.ok ? "ok" : "err");
    out.textContent = r.ok ? (r.data.message || action + ": accepted") : r.data.error;
  });

  // ---- participant information
  $("info-pid").addEventListener("change", (e) => { infoPidChosen = e.target.value; });
  $("info-form").addEventListener("submit", async (e) => {
    e.preventDefault();
    const pid = $("info-pid").value;
    const fields = {};
    document.querySelectorAll("#info-fields input").forEach((i) => { if (i.value !== "") fields[i.dataset.field] = i.value; });
    const r = await api("api/participants/" + encodeURIComponent(pid), { subject_code: $("info-code").value, fields: fields });
    const out = $("info-result");
    out.className = "result " + (r.ok ? "ok" : "err");
    out.textContent = r.ok ? "participant " + pid + ": saved" : r.data.error;
  });

  // ---- live updates
  function connect() {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    const ws = new WebSocket(proto + "//" + location.host + "/ws?token=" + encodeURIComponent(TOKEN));
    ws.onopen = () => { $("conn").textContent = "live"; $("conn").className = "badge on"; };
    ws.onmessage = (m) => { try { render(JSON.parse(m.data)); } catch (e) { console.error(e); } };
    ws.onclose = () => { $("conn").textContent = "reconnecting"; $("conn").className = "badge off"; setTimeout(connect, 1000); };
  }
  api("api/state").then((r) => { if (r.ok) render(r.data); });
  window.addEventListener("resize", () => { if (last) plot(last); });
  connect();
})();
