// The participant page: the pygame client's screens on a canvas, one WebSocket to the server.
// The own (blue) ball follows the mouse or the finger at once; the others' (orange) balls are
// drawn as the server's views show them. Hand samples go out at 40 Hz on a fixed grid of
// deadlines polled by setInterval (independent of the display's frame rate); a late timer catches
// up on the deadlines it missed, so the long-run rate stays 40 Hz. The clock is performance.now()
// in integer nanoseconds; the server measures its offset and the round trip via ping / pong.
"use strict";
(function () {
  const PERIOD_MS = 25, MAX_CATCHUP = 20, POLL_MS = 4, STALE_MS = 2500, RESEND_MS = 500, RETRY_MS = 1000;
  const X_LIMIT = 5;
  const C = {
    background: "#f4f4f0", bar: "#282c34", barText: "#ebebeb", text: "#1e1e1e", muted: "#6e6e6e",
    track: "#c8c8c4", countdown: "#deded8", own: "#1e64e6", other: "#f58c14", connected: "#3cb44b",
    connecting: "#e6aa00", lost: "#dc3228", ended: "#969696", button: "#e1e1dc", buttonBorder: "#5a5a5a",
    selected: "#141414", errorBg: "#781414",
  };
  const TITLES = { connecting: "Connecting", rejected: "Cannot take part", waiting: "Waiting for the others",
    countdown: "Get ready", trial: "Trial", rest: "Rest", questionnaire: "Question", end: "Finished" };

  const m = location.pathname.match(/\/p\/(\d+)/);
  const pid = m ? parseInt(m[1], 10) : 0;
  const token = new URLSearchParams(location.search).get("token") || "";
  const canvas = document.getElementById("screen");
  const ctx = canvas.getContext("2d");
  const nowNs = () => Math.round(performance.now() * 1e6);

  const st = {
    ws: null, open: false, everConnected: false, lastMsg: 0, refused: null,
    view: null, viewT: 0, ctrl: null, ctrlT: 0, ctrlEnd: null, prompt: null, promptEnd: null,
    answer: null, adm: null, maxSlot: 0, lateJoinTrial: null, ownX: 0, device: "browser-mouse",
    seq: 0, sent: 0, missed: 0, pongs: 0, targets: [],
  };

  // ------------------------------------------------------------------ connection
  function connect() {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    const url = proto + "//" + location.host + "/p/" + pid + "/ws?token=" + encodeURIComponent(token) +
      "&device=" + st.device;
    let ws;
    try { ws = new WebSocket(url); } catch (e) { setTimeout(connect, RETRY_MS); return; }
    st.ws = ws;
    ws.onopen = () => { st.open = true; };
    ws.onmessage = (ev) => onMessage(ev.data);
    ws.onclose = () => {
      st.open = false; st.ws = null;
      if (!st.refused) setTimeout(connect, RETRY_MS);
    };
    ws.onerror = () => {};
  }

  function send(obj) {
    if (st.ws && st.open && !st.refused) {
      st.ws.send(JSON.stringify(obj));
      return true;
    }
    return false;
  }

  function onMessage(text) {
    let d;
    try { d = JSON.parse(text); } catch (e) { return; }
    const now = performance.now();
    if (d.t === "refused") { st.refused = d; return; }
    st.lastMsg = now;
    if (d.t === "hello") { st.everConnected = true; return; }
    st.everConnected = true;
    if (d.t === "v") {
      const v = d.m;
      if (st.view && v.trial_index !== st.view.trial_index) st.maxSlot = 0;
      st.view = v; st.viewT = now;
      noteTrial(v.trial_index);
      if (v.state === "countdown" || v.state === "trial") { st.prompt = null; st.answer = null; }
      for (const b of v.balls) st.maxSlot = Math.max(st.maxSlot, b.slot);
    } else if (d.t === "c") {
      st.ctrl = d; st.ctrlT = now; st.ctrlEnd = d.rem_ms === null ? null : now + d.rem_ms;
      noteTrial(d.ti);
    } else if (d.t === "q") {
      if (!st.prompt || st.prompt.qid !== d.qid) {
        st.prompt = d; st.promptEnd = now + d.rem_ms;
        if (st.answer && st.answer.qid !== d.qid) st.answer = null;
      }
    } else if (d.t === "a") {
      const a = st.answer;
      if (a && a.qid === d.qid) { a.acked = true; a.accepted = d.accepted; a.reason = d.reason; }
    } else if (d.t === "adm") {
      if (d.status === "late_join" && (!st.adm || st.adm.status !== "late_join")) {
        st.lateJoinTrial = st.view ? st.view.trial_index : (st.ctrl ? st.ctrl.ti : null);
      }
      st.adm = d;
    } else if (d.t === "ping") {
      const rx = nowNs();
      if (send({ t: "pong", seq: d.seq, rx: rx, tx: nowNs() })) st.pongs += 1;
    }
  }

  function noteTrial(ti) {
    if (st.adm && st.adm.status === "late_join" && st.lateJoinTrial === null) st.lateJoinTrial = ti;
  }

  // ------------------------------------------------------------------ the 40 Hz sender
  let nextDeadline = performance.now() + PERIOD_MS;
  function sendSample(tMs) {
    const msg = { t: "hand", participant: pid, seq: st.seq, client_time_ns: Math.round(tMs * 1e6),
      x: Math.round(st.ownX * 1e5) / 1e5, device: st.device };
    if (send(msg)) { st.seq += 1; st.sent += 1; }
  }
  setInterval(() => {
    const now = performance.now();
    let late = now - nextDeadline;
    if (late > MAX_CATCHUP * PERIOD_MS) {
      const skip = Math.floor(late / PERIOD_MS);
      st.missed += skip; nextDeadline += skip * PERIOD_MS;
    }
    while (now >= nextDeadline) { sendSample(now); nextDeadline += PERIOD_MS; }
  }, POLL_MS);
  setInterval(() => {  // resend an unacknowledged answer
    const a = st.answer;
    if (a && !a.acked && performance.now() - a.sentAt >= RESEND_MS) sendAnswer(a);
  }, RESEND_MS / 2);

  function sendAnswer(a) {
    a.sentAt = performance.now();
    send({ t: "answer", participant: pid, question_id: a.qid, choice: a.choice, client_time_ns: nowNs() });
  }

  // ------------------------------------------------------------------ what to show (state.py's snapshot)
  function snapshot(now) {
    let link = "connected";
    if (!st.everConnected) link = "connecting";
    else if (!st.open || now - st.lastMsg > STALE_MS) link = "lost";
    const viewFresh = st.view && (!st.ctrl || st.viewT >= st.ctrlT);
    let state = viewFresh ? st.view.state : (st.ctrl ? st.ctrl.state : null);
    if (link === "lost" && state === "end") link = "ended";
    const s = { link: link, screen: null, balls: [], nRows: st.maxSlot, instruction: "move",
      admission: st.adm ? st.adm.status : null, admissionMessage: st.adm ? st.adm.message : null,
      trialIndex: null, nTrials: st.ctrl ? st.ctrl.n : null, remaining: null,
      present: st.ctrl ? st.ctrl.present : null, expected: st.ctrl ? st.ctrl.expected : null };
    if (st.refused) { s.screen = "rejected"; s.admission = st.refused.kind; s.admissionMessage = st.refused.message; return s; }
    if (s.admission === "unknown_participant" || s.admission === "taken") { s.screen = "rejected"; return s; }
    if (!st.everConnected) { s.screen = "connecting"; return s; }
    state = state || "waiting";
    s.trialIndex = st.view ? st.view.trial_index : null;
    if (st.ctrl && st.ctrl.ti !== null && s.trialIndex === null) s.trialIndex = st.ctrl.ti;
    if (st.ctrl && st.ctrlEnd !== null && st.ctrl.state === state) s.remaining = Math.max(0, (st.ctrlEnd - now) / 1000);
    let prompt = st.prompt;
    if (prompt && now > st.promptEnd && !(st.answer && st.answer.acked)) prompt = null;  // timed out
    if (s.admission === "late_join" && st.lateJoinTrial !== null && s.trialIndex !== null &&
        s.trialIndex !== st.lateJoinTrial) s.admission = "accepted";
    let screen = state;
    if (prompt && state !== "countdown" && state !== "trial" && state !== "end") screen = "questionnaire";
    else if (state === "questionnaire") screen = "rest";
    if (st.view && (screen === "countdown" || screen === "trial")) {
      s.balls = st.view.balls.slice().sort((a, b) => a.slot - b.slot);
      s.instruction = st.view.instruction;
    }
    if (prompt) for (const o of prompt.options) s.nRows = Math.max(s.nRows, o[0]);
    s.screen = screen;
    s.prompt = screen === "questionnaire" ? prompt : null;
    s.answer = screen === "questionnaire" ? st.answer : null;
    return s;
  }

  // ------------------------------------------------------------------ geometry (screen.py's Layout)
  function layout() {
    const w = canvas.clientWidth, h = canvas.clientHeight;
    const L = { w: w, h: h, barH: Math.max(36, Math.floor(h / 14)), footerH: Math.max(40, Math.floor(h / 10)),
      left: Math.max(30, Math.floor(w / 16)) };
    L.right = w - L.left;
    L.xToPx = (x) => L.left + (Math.min(X_LIMIT, Math.max(-X_LIMIT, x)) + X_LIMIT) / (2 * X_LIMIT) * (L.right - L.left);
    L.pxToX = (px) => Math.min(X_LIMIT, Math.max(-X_LIMIT, (px - L.left) / (L.right - L.left) * 2 * X_LIMIT - X_LIMIT));
    L.rows = (n) => {
      const top = L.barH + 16, bottom = h - L.footerH - 16, step = (bottom - top) / (n + 1);
      const ys = [];
      for (let i = 0; i <= n; i++) ys.push(Math.round(top + step * (i + 0.5)));
      return { ys: ys.slice(0, n), own: ys[n] };
    };
    L.radius = (n) => Math.max(8, Math.min(28, (h - L.barH - L.footerH - 32) / (n + 1) * 0.3));
    return L;
  }

  // ------------------------------------------------------------------ drawing
  function text(t, size, color, x, y, align) {
    ctx.font = Math.round(size * 0.72) + "px sans-serif";
    ctx.fillStyle = color; ctx.textAlign = align || "center"; ctx.textBaseline = "middle";
    ctx.fillText(t, x, y);
    return ctx.measureText(t).width;
  }
  function wrapped(t, size, color, cx, top, maxW) {
    ctx.font = Math.round(size * 0.72) + "px sans-serif";
    const lines = []; let line = "";
    for (const word of t.split(/\s+/)) {
      const trial = (line + " " + word).trim();
      if (ctx.measureText(trial).width > maxW && line) { lines.push(line); line = word; } else line = trial;
    }
    if (line) lines.push(line);
    let y = top;
    for (const ln of lines) { text(ln, size, color, cx, y + size / 2); y += size + 2; }
    return y;
  }
  function big(L, t, yFrac, sizeFrac, color) {
    return wrapped(t, Math.max(24, Math.floor(L.h * sizeFrac)), color || C.text, L.w / 2, Math.floor(L.h * yFrac), L.w - 2 * L.left);
  }
  function ball(x, y, r, color) { ctx.beginPath(); ctx.arc(x, y, r, 0, 2 * Math.PI); ctx.fillStyle = color; ctx.fill(); }
  function track(L, y) { ctx.strokeStyle = C.track; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(L.left, y); ctx.lineTo(L.right, y); ctx.stroke(); }
  function tracksAndBalls(L, n, balls, ownY) {
    const rows = L.rows(n), r = L.radius(n);
    const oy = ownY === undefined ? rows.own : ownY;
    for (const y of rows.ys.concat([oy])) track(L, y);
    for (const b of balls) if (b.slot >= 1 && b.slot <= n) ball(L.xToPx(b.x), rows.ys[b.slot - 1], r, C.other);
    ball(L.xToPx(st.ownX), oy, r, C.own);
  }
  function bar(L, s) {
    ctx.fillStyle = C.bar; ctx.fillRect(0, 0, L.w, L.barH);
    const size = Math.floor(L.barH * 0.55);
    let title = TITLES[s.screen] || s.screen;
    if (["countdown", "trial", "rest", "questionnaire"].includes(s.screen) && s.trialIndex !== null) {
      title += " \u2014 trial " + (s.trialIndex + 1) + (s.nTrials ? " of " + s.nTrials : "");
    }
    text("Participant " + pid + "   \u00b7   " + title, size, C.barText, 12, L.barH / 2, "left");
    const label = { connected: "connected", connecting: "connecting\u2026", lost: "connection lost \u2014 reconnecting\u2026",
      ended: "session closed" }[s.link];
    const w = text(label, size, C.barText, L.w - 12, L.barH / 2, "right");
    ball(L.w - 12 - w - 14, L.barH / 2, Math.max(5, L.barH / 5), C[s.link]);
  }

  function draw() {
    const dpr = window.devicePixelRatio || 1;
    const cw = Math.round(canvas.clientWidth * dpr), ch = Math.round(canvas.clientHeight * dpr);
    if (canvas.width !== cw || canvas.height !== ch) { canvas.width = cw; canvas.height = ch; }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const now = performance.now(), s = snapshot(now), L = layout();
    ctx.fillStyle = C.background; ctx.fillRect(0, 0, L.w, L.h);
    let footer = null, targets = [];
    const n = Math.max(s.nRows, ...s.balls.map((b) => b.slot), 0);
    const sc = s.screen;
    if (sc === "connecting") {
      big(L, "Connecting to the server\u2026", 0.35, 0.06);
      big(L, "Please wait: the experiment starts when everyone is connected.", 0.50, 0.04, C.muted);
      tracksAndBalls(L, 0, [], Math.floor(L.h * 0.72));
    } else if (sc === "rejected") {
      ctx.fillStyle = C.errorBg; ctx.fillRect(0, 0, L.w, L.h);
      const head = { unknown_participant: "Participant number " + pid + " is not part of this session.",
        taken: "Participant number " + pid + " is already in use on another computer.",
        wrong_token: "This link is not valid.", expired: "This link has expired." }[s.admission] || "This computer cannot take part.";
      const bottom = big(L, head, 0.30, 0.06, "#ffffff");
      if (s.admissionMessage) wrapped(s.admissionMessage, Math.max(18, L.h / 26), "#ffe6e6", L.w / 2, bottom + 20, L.w - 2 * L.left);
      footer = ["Please contact the experimenter.", "#ffffff"];
    } else if (sc === "waiting") {
      const k = s.present !== null && s.expected ? " (" + s.present + " of " + s.expected + " here)" : "";
      big(L, "Waiting for the other participants" + k + "\u2026", 0.32, 0.06);
      tracksAndBalls(L, 0, [], Math.floor(L.h * 0.68));
      footer = ["You can try your mouse or finger: the blue ball follows it."];
    } else if (sc === "countdown" || sc === "trial") {
      if (s.admission === "late_join" && !s.balls.length) {
        big(L, "You joined during a trial.", 0.30, 0.06);
        big(L, "Please wait: you take part from the next one.", 0.45, 0.045, C.muted);
        tracksAndBalls(L, 0, [], Math.floor(L.h * 0.68));
      } else if (s.instruction === "rest") {
        big(L, "Please rest your hand during this trial.", 0.38, 0.07);
        footer = ["Keep still; the next trial will tell you when to move."];
      } else {
        if (sc === "countdown") {
          const secs = s.remaining !== null ? Math.ceil(s.remaining) : null;
          const playH = L.h - L.barH - L.footerH;
          text(secs ? String(secs) : "Get ready", Math.max(60, playH), C.countdown, L.w / 2, L.barH + playH / 2 + playH / 20);
          footer = ["Get ready to move left and right."];
        } else footer = ["Move smoothly left and right, in time with the others."];
        tracksAndBalls(L, n, s.balls);
      }
      if (s.admission === "late_join") footer = ["Late join: you play from the next trial.", C.lost];
    } else if (sc === "rest") {
      big(L, "Rest.", 0.30, 0.09);
      const nxt = s.remaining ? "The next trial starts in " + Math.ceil(s.remaining) + " s." : "The next trial starts soon.";
      big(L, nxt, 0.50, 0.05, C.muted);
    } else if (sc === "questionnaire" && s.prompt) {
      targets = questionnaire(L, s);
    } else if (sc === "end") {
      big(L, "The session is over.", 0.33, 0.08);
      big(L, "Thank you for taking part! You can close this page.", 0.52, 0.06, C.muted);
    }
    if (footer) text(footer[0], Math.max(18, L.footerH / 2), footer[1] || C.muted, L.w / 2, L.h - L.footerH / 2);
    if (s.link === "lost" && !["connecting", "rejected", "end"].includes(sc)) lostPanel(L);
    bar(L, s);
    st.targets = targets;
    document.body.dataset.screen = sc; document.body.dataset.link = s.link;
    document.getElementById("targets").textContent = JSON.stringify(targets);
    document.getElementById("stats").textContent = JSON.stringify({ sent: st.sent, missed: st.missed, pongs: st.pongs,
      seq: st.seq, answer: st.answer ? { qid: st.answer.qid, choice: st.answer.choice, acked: st.answer.acked, accepted: st.answer.accepted } : null });
    requestAnimationFrame(draw);
  }

  function lostPanel(L) {
    const size = Math.max(20, L.h / 22), w = Math.min(L.w - 20, 16 * size), h = 2 * size + 32;
    const x = (L.w - w) / 2, y = (L.barH + L.h - L.footerH) / 2 - h / 2;
    ctx.fillStyle = C.lost; ctx.fillRect(x, y, w, h);
    text("Connection to the server lost.", size, "#ffffff", L.w / 2, y + 16 + size / 2);
    text("Reconnecting by itself \u2014 please wait.", size, "#ffffff", L.w / 2, y + 16 + 1.5 * size);
  }

  function questionnaire(L, s) {
    const p = s.prompt, a = s.answer;
    const slotOpts = p.options.filter((o) => o[0] > 0), noneOpts = p.options.filter((o) => o[0] === 0);
    const n = Math.max(s.nRows, ...slotOpts.map((o) => o[0]));
    const rows = L.rows(n), r = L.radius(n), cx = L.w / 2, chosen = a ? a.choice : null;
    wrapped(p.text, Math.max(20, L.h / 24), C.text, L.w / 2, L.barH + 8, L.w - 2 * L.left);
    const targets = [];
    for (const o of slotOpts) {
      const y = rows.ys[o[0] - 1];
      track(L, y); ball(cx, y, r, C.other);
      if (chosen === o[0]) { ctx.strokeStyle = C.selected; ctx.lineWidth = 4; ctx.beginPath(); ctx.arc(cx, y, r + 6, 0, 2 * Math.PI); ctx.stroke(); }
      text(o[1], Math.max(18, r), C.text, cx + r + 16, y, "left");
      const tw = Math.max(4 * r, L.w / 5), th = Math.max(2 * r + 8, 24);
      targets.push({ value: o[0], x: cx - tw / 2, y: y - th / 2, w: tw, h: th });
    }
    for (const o of noneOpts) {
      const w = Math.max(160, L.w / 6), h = Math.max(36, Math.min(L.footerH, 2 * r + 12));
      const x = L.w / 2 - w / 2, y = rows.own - h / 2;
      ctx.fillStyle = C.button; ctx.fillRect(x, y, w, h);
      ctx.strokeStyle = chosen === 0 ? C.selected : C.buttonBorder; ctx.lineWidth = chosen === 0 ? 4 : 2; ctx.strokeRect(x, y, w, h);
      text(o[1], Math.max(20, h / 2), C.text, L.w / 2, rows.own);
      targets.push({ value: 0, x: x, y: y, w: w, h: h });
    }
    let status = "Click the ball you think was the virtual player, or the button if there was none.", color = C.muted;
    if (a) {
      if (!a.acked) { status = "Sending your answer\u2026"; color = C.connecting; }
      else if (a.accepted) { status = "Thank you \u2014 your answer was received."; color = C.connected; }
      else { status = "Answer not accepted (" + (a.reason || "no reason given") + "): please choose again."; color = C.lost; }
    }
    text(status, Math.max(16, L.footerH / 2 - 4), color, L.w / 2, L.h - L.footerH / 2 + 8);
    return targets;
  }

  // ------------------------------------------------------------------ input
  function pointer(ev) {
    st.device = ev.pointerType === "touch" || ev.pointerType === "pen" ? "browser-touch" : "browser-mouse";
    const rect = canvas.getBoundingClientRect();
    st.ownX = layout().pxToX(ev.clientX - rect.left);
  }
  canvas.addEventListener("pointermove", pointer);
  canvas.addEventListener("pointerdown", (ev) => {
    pointer(ev);
    const rect = canvas.getBoundingClientRect(), x = ev.clientX - rect.left, y = ev.clientY - rect.top;
    const s = snapshot(performance.now());
    if (s.screen !== "questionnaire" || !s.prompt) return;
    if (st.answer && st.answer.acked && st.answer.accepted) return;
    for (const t of st.targets) {
      if (x >= t.x && x <= t.x + t.w && y >= t.y && y <= t.y + t.h) {
        st.answer = { qid: s.prompt.qid, choice: t.value, sentAt: 0, acked: false, accepted: false, reason: null };
        sendAnswer(st.answer);
        return;
      }
    }
  });
  if (window.matchMedia && window.matchMedia("(pointer: coarse)").matches) st.device = "browser-touch";

  connect();
  requestAnimationFrame(draw);
})();
